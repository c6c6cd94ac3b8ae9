"""Pictures: the figures the chapters draw, small functions over matplotlib axes that take the
package's arrays as they are (:mod:`~ffksm_lite.viz.plots`: frames and masks side by side, joint
traces, a predicted body over the true one), and the joint-slider pose viewer that shows a shipped
self-model's belief beside the simulator's truth (:mod:`~ffksm_lite.viz.viewer`).

Used by every chapter; the viewer is explained in chapter 5.
"""
