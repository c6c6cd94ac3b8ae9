"""ffksm_lite: the helper package of ffksm-book.

A reproduction of "Teaching Robots to Build Simulations of Themselves" (Hu, Lin, Lipson). The
notebooks in ``notebooks/`` tell the story; everything they reuse lives here, in layers, each a
folder that imports only from the layers below it (``tests/test_structure.py`` keeps it so):

=============  ==========================================================  ===========
layer          what it holds                                               chapters
=============  ==========================================================  ===========
(base)         files, configs, paths, statistics, run locks, provenance    all
``robot``      descriptions, arms, kinematics, the camera, the simulator   1, 10
``collection`` babbling, record logs, datasets, segmentation, checks       1, 2
``selfmodel``  the FFKSM: rays, model, renderers, training, queries,       3, 4, 5
               evaluation, checkpoints, the shipped models
``tasks``      IK and the spiral, RRT planning, damage                     6, 7, 8
``rig``        a real rig of LX bus servos and a camera, and its emulator  9
``viz``        the chapters' figures and the pose viewer                   all
``book``       profiles, claims, results, executing and publishing         (none)
``cli``        ``python -m ffksm_lite VERB``: a table of verbs             (none)
=============  ==========================================================  ===========

Each module's docstring names the chapter that explains it (or says that no chapter explains it:
the base, the book's machinery, the command line). Importing the package has no side effects.
"""

__version__ = "0.1.0"
