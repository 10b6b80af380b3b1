# Named joint configurations. Units: given by 'units' (radians here, to keep the SRDF
# values exact; degrees in comments). Joints omitted default to 0.
# home: MoveIt SRDF group states right_arm_home / left_arm_home of the public description
#       (arms hanging beside the body, hands at (0.0002, +-0.1687, 0.1489) m), head straight.
units: radians
poses:
  home:
    HeadYaw: 0.0
    HeadPitch: 0.0
    RightShoulderPitch: -1.57     # -89.95 deg (arm down)
    RightShoulderRoll: -0.9599    # -55.00 deg
    RightElbowRoll: -0.6108       # -35.00 deg
    LeftShoulderPitch: 1.57       # +89.95 deg (arm down, mirrored sign)
    LeftShoulderRoll: -0.9599
    LeftElbowRoll: -0.6108
