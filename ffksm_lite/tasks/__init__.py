"""The tasks the paper gives its learned body, and the experiments that measure them.

Algorithms: gradient IK through the end-effector model and the paper's spiral
(:mod:`~ffksm_lite.tasks.ik`), RRT with the self-model's collision test
(:mod:`~ffksm_lite.tasks.rrt`), and the divergence scores that notice damage
(:mod:`~ffksm_lite.tasks.detection`). Experiments, each with one config dataclass that a profile
sets at its scale and the command line builds from the same fields: the spiral
(:mod:`~ffksm_lite.tasks.spiral`), planning (:mod:`~ffksm_lite.tasks.planning`) and damage
(:mod:`~ffksm_lite.tasks.damage`).

Explained in chapters 6 (IK along the spiral), 7 (RRT planning) and 8 (damage).
"""
