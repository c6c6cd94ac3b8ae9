"""Pictures: the figures the chapters draw (:mod:`~ffksm_lite.viz.plots`) and the joint-slider
pose viewer (:mod:`~ffksm_lite.viz.viewer`).

Used by every chapter; the viewer is explained in chapter 5.
"""
