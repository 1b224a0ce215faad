"""Shared by the RCAS packages: the track map (one home for it) and ROS helpers."""
