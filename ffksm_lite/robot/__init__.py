"""The robot world: what the robot is and how the world shows it, before any learning.

Descriptions (the book's generated arms, :mod:`~ffksm_lite.robot.arms`; a published ROS
description, :mod:`~ffksm_lite.robot.description`), the strict four-joint model every other layer
reads (:mod:`~ffksm_lite.robot.urdf`), rigid transforms and the virtual frame X'
(:mod:`~ffksm_lite.robot.transforms`), the true solid body (:mod:`~ffksm_lite.robot.body`), the
pinhole camera (:mod:`~ffksm_lite.robot.camera`), and the robot backends: the interface
(:mod:`~ffksm_lite.robot.backend`) and the pybullet world (:mod:`~ffksm_lite.robot.sim`).

Explained in chapters 1 (the arms, the camera, the simulator) and 10 (your own arm's description).
"""
