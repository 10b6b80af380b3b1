# QTrobot V1 joint limits used by this project.
# Units: degrees (lower/upper), degrees/s (velocity), degrees/s^2 (acceleration).
# Code converts to radians (solvers.robot_model.JointLimits).
#
# Position limits: LuxAI docs "QTrobot V1" motor page (docs/v1/modules/motors.html),
# enforced by each motor's embedded controller. Note: the public URDF has HeadYaw +-60,
# the V1 docs say +-90; this file follows the docs (limits_v2.yaml has +-60).
#
# Velocity / acceleration: NO public rated speed or acceleration exists for QTrobot's servos.
# These are deliberately conservative defaults, not measured values:
#  - the docs say HeadPitch cannot run above 20 % of the maximum velocity -> HeadPitch slowest;
#  - gestures are recorded at 20 Hz and the gesture controller slows fast moves down, so demonstrations
#    replayed on the robot are smooth, moderate-speed motions;
#  - arm joints: 60 deg/s and 150 deg/s^2 (a 90 deg swing takes >= ~2 s with ramps);
#  - head yaw 45 deg/s, 100 deg/s^2; head pitch 20 deg/s, 50 deg/s^2.
# Override with a partial YAML of the same format (retarget.robot.load_limits(overrides=...)),
# e.g. after measuring the real robot.
units: degrees
variant: v1
joints:
  HeadYaw:            {lower: -90.0,  upper: 90.0,  velocity: 45.0, acceleration: 100.0}
  HeadPitch:          {lower: -15.0,  upper: 25.0,  velocity: 20.0, acceleration: 50.0}
  RightShoulderPitch: {lower: -140.0, upper: 140.0, velocity: 60.0, acceleration: 150.0}
  RightShoulderRoll:  {lower: -75.0,  upper: 7.0,   velocity: 60.0, acceleration: 150.0}
  RightElbowRoll:     {lower: -90.0,  upper: -7.0,  velocity: 60.0, acceleration: 150.0}
  LeftShoulderPitch:  {lower: -140.0, upper: 140.0, velocity: 60.0, acceleration: 150.0}
  LeftShoulderRoll:   {lower: -75.0,  upper: 7.0,   velocity: 60.0, acceleration: 150.0}
  LeftElbowRoll:      {lower: -90.0,  upper: -7.0,  velocity: 60.0, acceleration: 150.0}
