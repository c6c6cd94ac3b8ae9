"""The self-model: the paper's FFKSM, how it renders, how it is trained, and what it knows.

The paper's model reads on its own: the rays and the virtual frame (:mod:`~ffksm_lite.selfmodel.rays`),
the network (:mod:`~ffksm_lite.selfmodel.model`), the renderers, one function per formula
(:mod:`~ffksm_lite.selfmodel.render`), and the model seen through the camera
(:mod:`~ffksm_lite.selfmodel.view`). Around it: training (:mod:`~ffksm_lite.selfmodel.train`, its
batches of rays :mod:`~ffksm_lite.selfmodel.sampling`, many processes
:mod:`~ffksm_lite.selfmodel.distributed`), checkpoints (:mod:`~ffksm_lite.selfmodel.checkpoint`),
the bfloat16 policy (:mod:`~ffksm_lite.selfmodel.precision`), the 3D body and the end effector
(:mod:`~ffksm_lite.selfmodel.query`), evaluation against baselines and the truth
(:mod:`~ffksm_lite.selfmodel.evaluate`), and the shipped models: their recipes and files
(:mod:`~ffksm_lite.selfmodel.shipped`) and making and scoring them (:mod:`~ffksm_lite.selfmodel.ship`).

Explained in chapters 3 (the model and its training), 4 (the renderers) and 5 (morphology and
evaluation, the shipped models).
"""
