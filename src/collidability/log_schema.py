"""How a logged quantity is declared: its per-step array's shape, unit and meaning, and the
``metrics.json`` fields that reduce it.

:class:`collidability.simulation_log.SimulationLog` declares its arrays with :func:`per_step`; a
record field the log keeps under its own name declares its array where it is defined, with
:func:`logged` (the filter's :class:`~collidability.control.safety_settings.SafetyRecord` fields
become the log's ``safety_<name>`` arrays), so that a new logged quantity is declared once.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .errors import CollidabilityError

#: How a per-step array's run metric reduces its filled rows (:meth:`SimulationLog.run_metrics`),
#: and what it gives for a run of no step: ``steps`` counts the rows where it is set (non-zero),
#: ``max`` / ``min`` / ``mean`` take its extreme or mean.
REDUCTIONS = {"steps": 0, "max": 0.0, "min": None, "mean": None}

#: The trailing shapes a per-step array may have (:func:`per_step`'s ``axes``).
AXES = ("", "nq", "nv", "m", "3", "k3", "k4", "kinds")


@dataclass(frozen=True)
class RunMetric:
    """A ``metrics.json`` field that reduces one per-step array of :class:`SimulationLog`
    (``reduce``: a key of :data:`REDUCTIONS`)."""

    name: str
    reduce: str
    meaning: str

    def __post_init__(self) -> None:
        if self.reduce not in REDUCTIONS:
            raise CollidabilityError(f"run metric {self.name!r}: reduce {self.reduce!r} is not one of {sorted(REDUCTIONS)}")


def array_declaration(axes: str = "", dtype: type = float, unit: str = "", meaning: str = "",
                      metrics: tuple[RunMetric, ...] = (), fill: float = 0.0) -> dict[str, Any]:
    """A per-step array's declaration: ``axes`` names its trailing shape (``nq``, ``nv``, ``m``
    task rows, ``3``, ``k3`` obstacles x 3, ``k4`` obstacles x 4, ``kinds`` safety row kinds;
    empty: one value), ``unit`` and ``meaning`` are its ``trajectory.npz`` entry, ``metrics``
    the ``metrics.json`` fields that reduce it, and ``fill`` the value of its rows before they
    are written (0, or ``inf`` for a smallest distance)."""
    if axes not in AXES:
        raise CollidabilityError(f"a per-step array's axes {axes!r} is not one of {list(AXES)}")
    return {"axes": axes, "dtype": dtype, "unit": unit, "meaning": meaning, "metrics": metrics, "fill": fill}


def per_step(axes: str = "", dtype: type = float, unit: str = "", meaning: str = "",
             metrics: tuple[RunMetric, ...] = (), fill: float = 0.0) -> Any:
    """A per-step array of :class:`SimulationLog` (a dataclass field), declared once
    (:func:`array_declaration`'s arguments).

    A field named as a :class:`StepRecord` field is copied from the law's record each step (but
    ``tau``, which goes to ``tau_nominal``)."""
    return dataclasses.field(metadata=array_declaration(axes, dtype, unit, meaning, metrics, fill))


def logged(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING, axes: str = "",
           dtype: type = float, unit: str = "", meaning: str = "", metrics: tuple[RunMetric, ...] = (),
           fill: float = 0.0) -> Any:
    """A record's field (with its ``default`` or ``default_factory``) that the log keeps per step,
    with its array's declaration (:func:`array_declaration`'s arguments) in its metadata
    (``"log"``)."""
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata={"log": array_declaration(axes, dtype, unit, meaning, metrics, fill)})
