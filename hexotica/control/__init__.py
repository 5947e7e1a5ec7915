"""The robot's mind on a slave: the seed's LEG.LIB and ERROR.LIB (see docs/control.md).

- :mod:`~hexotica.control.kinematics`: forward and inverse kinematics, Jacobian, damped
  least squares (numpy reference, plain-float hot path).
- :mod:`~hexotica.control.description`: the robot description (``hexotica/data/robot.toml``).
- :mod:`~hexotica.control.latch`: ERROR.LIB's latch; :mod:`~hexotica.control.monitors`: the
  joint monitors that feed it.
- :mod:`~hexotica.control.leg`: LEG.LIB's leg controller; :mod:`~hexotica.control.handlers`:
  ``leg_handler`` and ``leg_handler_pid`` as fixed-rate tasks.
- :mod:`~hexotica.control.simulated`: a slave's simulated joints, from the description.

Nothing is imported here, so that importing one module (the kinematics, say) does not pull in
the devices and the runtime.
"""
