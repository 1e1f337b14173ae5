"""The numpy barrier rows, point kinematics and link-link bounds of the safety filter, the reference
of ``control._safety_kernel``. They live in :mod:`collidability.control._safety_numpy`, because
``SafetyFilter(backend="numpy")`` runs them and the product never imports this package; this module
names them among the references."""

from ..control._safety_numpy import obstacle_rows, point_kinematics, self_collision_lower_bounds  # noqa: F401
