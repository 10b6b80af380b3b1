"""Executing joint-space motions: robot interfaces, the servo model, executors.

* :mod:`.interface`: :class:`~retarget.execution.interface.RobotInterface`
  (``read()``, ``command(q)``, ``tick()``, ``joint_names``, ``control_rate_hz``),
  :class:`~retarget.execution.interface.SimulatedRobot` and
  :class:`~retarget.execution.interface.OpenLoopRobot`.
* :mod:`.servo`: :class:`~retarget.execution.servo.ServoConfig` (frozen) and the
  stateful :class:`~retarget.execution.servo.ServoModel` (``step(dt)``).
* :mod:`.pid`: the paper's Alg. 1 (:func:`~retarget.execution.pid.reproduce_motion`).
* :mod:`.limits`: joint limits in the project's joint order.

Nothing heavy is imported here; import the submodules.
"""
