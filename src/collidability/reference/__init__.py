"""Plain numpy references of every compiled kernel, kept apart from the product.

The control loop runs compiled (numba) kernels. Each has one reference here, written with numpy
and no loops where it can be, which the tests hold it against. The product never imports this
package: the two references that a ``backend="numpy"`` option runs live beside their kernels
(``measures/_collidability_numpy.py``, ``control/_safety_numpy.py``) and are named here.

| compiled kernel | reference | ``backend="numpy"`` of |
|---|---|---|
| ``measures._collidability_kernel`` (pairs, reverse-mode gradients) | :mod:`.collidability` (complex-step gradients) | ``CollidabilityMeasure`` |
| the same, values only | :mod:`.paper`: Eqs. 10-33 transcribed per pair, sharing no code | tests only |
| ``geometry._distance_kernel.polish_ellipsoid_sphere`` | :func:`.geometry.polish_ellipsoid_sphere` | tests only |
| ``_kinematics_kernel`` (pseudo-inverse, ``dJ/dq``, manipulability gradient) | :mod:`.kinematics` | tests only |
| ``control._control_kernel`` (null-space torque, saturation) | :mod:`.control` | tests only |
| ``control._safety_kernel`` (barrier rows, point kinematics, link-link bounds) | :mod:`.safety` | ``SafetyFilter`` |
| ``measures._min_distance_kernel`` (the baseline's value and gradient from its pair distances) | :mod:`.min_distance` | tests only |
| ``engines._chain_kernel`` (ABA, RK4, and the state update: CRBA, RNEA, Jacobians and their rates) | Pinocchio itself (``aba``, ``integrate``, ``crba``, ``nonLinearEffects``, ``computeJointJacobiansTimeVariation``, frame Jacobians) | ``RobotState``, ``PinocchioEngine``, ``build_experiment`` (``backend="python"``) |
"""
