"""The numpy pair function of the collidability measure (complex-step gradients), the reference of
``measures._collidability_kernel``. It lives in :mod:`collidability.measures._collidability_numpy`,
because ``CollidabilityMeasure(backend="numpy")`` runs it and the product never imports this package;
this module names it among the references."""

from ..measures._collidability_numpy import (  # noqa: F401
    BRANCH_NAMES,
    COLLISION,
    PENETRATION,
    SPLINE,
    ZERO,
    classify,
    pair_values,
    pair_values_and_gradients,
)
