"""Retargeting: hand keypoints (human MANO order or another robot's) -> robot joint values, with mink."""
