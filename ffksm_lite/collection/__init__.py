"""Collection: motor babbling with the paper's feedback rule, and the dataset it leaves.

The schedules and the feedback rule (:mod:`~ffksm_lite.collection.babble`), the durable record
log (:mod:`~ffksm_lite.collection.records`), the collection loop on any backend, resumable
(:mod:`~ffksm_lite.collection.collect`), the dataset's files and splits
(:mod:`~ffksm_lite.collection.dataset`), the simulated datasets the book shares, named by what they
hold (:mod:`~ffksm_lite.collection.simulated`), segmentation
(:mod:`~ffksm_lite.collection.segment`) and the checks a collection reports
(:mod:`~ffksm_lite.collection.checks`).

Explained in chapters 1 (babbling, datasets) and 2 (segmentation).
"""
