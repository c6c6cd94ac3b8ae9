"""The real robot (chapter 9): an LX bus-servo arm, its cameras, and the babbling loop on it.

A leaf of the package, used by the command line and chapter 9, as lerobot keeps its ``motors/``
and ``cameras/`` apart:

* :mod:`~ffksm_lite.rig.protocol`: the LX serial packets (bytes, checksums, a streaming reader);
* :mod:`~ffksm_lite.rig.bus`: the driver over pyserial (validated replies, bounded retries, scans);
* :mod:`~ffksm_lite.rig.calibration`: ticks <-> degrees per joint and the limits enforced before sending;
* :mod:`~ffksm_lite.rig.arm`: four servos and a camera behind :class:`~ffksm_lite.robot.backend.RobotBackend`;
* :mod:`~ffksm_lite.rig.cameras`: the :class:`~ffksm_lite.rig.cameras.Camera` protocol, OpenCV devices
  and video files, image folders, the emulated camera, the rig's crop / rotate / resize;
* :mod:`~ffksm_lite.rig.emulator` and :mod:`~ffksm_lite.rig.protocol_emulated`: a byte-level emulated
  bus driving the pybullet arm, reachable as the pyserial URL ``emulated://arm2?...`` (pyserial
  finds a URL's handler as ``protocol_<scheme>`` in a package, hence that module's name);
* :mod:`~ffksm_lite.rig.collect`: the book's babbling collection on a rig, and the simulator's truth for it;
* :mod:`~ffksm_lite.rig.video`: filming a session, and a video + joint log into a dataset;
* :mod:`~ffksm_lite.rig.cli`: the ``servo`` verbs.
"""
