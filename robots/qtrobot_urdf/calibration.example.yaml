# Per-robot calibration (example values; copy and edit for your robot).
# Units: degrees. Every joint and every key is optional.
#
# zero_offset: robot reading = model angle + zero_offset.
#   e.g. zero_offset 2.0 for HeadYaw means the robot reports 2.0 deg when the model is at 0 deg.
#   solvers.robot_model.Calibration.to_robot(q_model) / .to_model(q_robot) convert both ways.
# lower / upper: the robot's own READINGS at the mechanical stops, found by driving each joint
#   slowly to its stop and reading /qt_robot/joints/state (as the paper did). They replace the
#   variant's position limits after conversion to model angles (reading - zero_offset).
units: degrees
robot: QT-example
joints:
  HeadYaw:           {zero_offset: 0.0}
  HeadPitch:         {zero_offset: 1.5, lower: -13.5, upper: 24.0}
  RightShoulderRoll: {zero_offset: -2.0, lower: -76.0, upper: 4.0}
  LeftElbowRoll:     {lower: -88.0}
