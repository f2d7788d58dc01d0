"""The vision node's detection pipeline, free of rospy.

Depth background subtraction (MOG2) -> morphology and connected components -> HOG and colour
features -> SVM with an "unknown" outcome -> 3D position from the depth point cloud. See docs/vision.md.
"""
