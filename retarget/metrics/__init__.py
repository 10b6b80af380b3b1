"""Every metric the project reports, defined once.

``tracking``: execution errors (the paper's E_t). ``pose``: how well a robot
motion matches the human (direction errors, hand error, clearance, jerk).
"""
