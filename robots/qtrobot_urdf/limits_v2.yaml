# QTrobot V2 joint limits used by this project.
# Units: degrees (lower/upper), degrees/s (velocity), degrees/s^2 (acceleration).
#
# Position limits: LuxAI docs "QTrobot V2" motor page (docs/modules/motors.html); the V3 SDK
# (robot-sdk-python arms_solver.py / head_solver.py) uses the same shoulder and head ranges.
#
# Velocity / acceleration: no public rated speed exists; the same conservative defaults as
# limits_v1.yaml (see the reasons there and in README.md). Override with a partial YAML.
units: degrees
variant: v2
joints:
  HeadYaw:            {lower: -60.0,  upper: 60.0,  velocity: 45.0, acceleration: 100.0}
  HeadPitch:          {lower: -25.0,  upper: 25.0,  velocity: 20.0, acceleration: 50.0}
  RightShoulderPitch: {lower: -140.0, upper: 140.0, velocity: 60.0, acceleration: 150.0}
  RightShoulderRoll:  {lower: -75.0,  upper: -5.0,  velocity: 60.0, acceleration: 150.0}
  RightElbowRoll:     {lower: -80.0,  upper: -5.0,  velocity: 60.0, acceleration: 150.0}
  LeftShoulderPitch:  {lower: -140.0, upper: 140.0, velocity: 60.0, acceleration: 150.0}
  LeftShoulderRoll:   {lower: -75.0,  upper: -5.0,  velocity: 60.0, acceleration: 150.0}
  LeftElbowRoll:      {lower: -80.0,  upper: -5.0,  velocity: 60.0, acceleration: 150.0}
