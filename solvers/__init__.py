"""Numerics for robot motion: kinematics, collision distances, QPs, timing.

This package knows nothing about skeletons or demonstrations; it works on
joint vectors (radians, in an order the caller names) and robot descriptions.
"""
