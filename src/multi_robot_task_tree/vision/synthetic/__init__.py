"""Synthetic data for the vision model: labelled scenes rendered with the simulator, for training and
held-out evaluation.

This is the one part of ``vision/`` that needs the simulator (pybullet, the sim's world and objects):
it renders the scenes the classifier learns from. The detection pipeline and the service the vision
node runs (``vision/*.py``) depend on a camera only, and never import this package.
"""
