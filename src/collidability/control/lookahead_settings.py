"""The look-ahead supervisor's settings and its two modes (:mod:`collidability.control.lookahead`).

:class:`LookaheadSettings` is YAML's ``controller.safety.lookahead``. The modes are what the loops
read from a supervisor: ``NOMINAL`` runs the paper's law, ``BACKUP`` the hold-still backup.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import CollidabilityError

NOMINAL, BACKUP = "nominal", "backup"


@dataclass(frozen=True)
class LookaheadSettings:
    """Parameters of :class:`LookaheadSupervisor` (YAML ``controller.safety.lookahead``).

    Attributes:
        enabled: run the supervisor (with the safety filter on).
        horizon: how far the backup's prediction looks [s].
        check_period: in nominal mode, at most one prediction per this period [s].
        resume_check_period: in backup mode, one prediction per this period [s].
        switch_clearance: hand over to the backup when its predicted clearance is below this [m].
        resume_clearance: give the task back when it is at least this [m]
            (``>= switch_clearance``).
        hold_damping: the backup :class:`HoldController`'s joint damping ``K_d`` [1/s].
        prediction_dt: the prediction's time step [s] (``None``: the control period). A coarser
            step is cheaper; the prediction then approximates what the backup does at the control
            period (``tests/test_lookahead.py`` bounds the difference on study scenes).
        spread_steps: ``None`` (the default, as the studies ran): a due prediction runs whole in
            the control step where it is due, which then takes as long as the prediction
            (hundreds of ms with the filter acting). A number: the prediction advances by that
            many of its steps per control step, from the state of the step where it was due,
            and its decision applies at the step where it ends, so no control step carries
            more than that slice. The decision is then late by up to the prediction's steps over
            ``spread_steps`` control steps: with the defaults and ``spread_steps: 4``, 63 steps,
            63 ms at 1 kHz, within one check period (choose ``spread_steps`` so that it is at
            your rate). ``auto``: the fewest steps per control step that finish a prediction
            within one check period (``ceil(horizon / prediction_dt / (check_period / dt))``: 3
            with the defaults at 1 kHz, a decision at most 84 ms late). A robot's loop wants this.
        concurrent: run each prediction in a worker process beside the loop (forked once, at the
            first check). The prediction starts from the state of the step where it is due, as
            always; its decision applies exactly one period later (``check_period``, or
            ``resume_check_period`` in backup mode), at the step where the next check would be
            due, and the next prediction leaves then. So a control step only hands the state
            over and reads the answer, and the run is the same on every machine (a step waits
            for the worker only where it has not answered within the period). Where the
            loop's process is pinned to some CPUs, the worker runs on the others. Not with
            ``spread_steps``. Needs the ``fork`` start method (Linux, macOS).
    """

    enabled: bool = False
    horizon: float = 2.0
    check_period: float = 0.1
    resume_check_period: float = 0.2
    switch_clearance: float = 0.01
    resume_clearance: float = 0.02
    hold_damping: float = 10.0
    prediction_dt: float | None = 0.008
    spread_steps: int | Literal["auto"] | None = None
    concurrent: bool = False

    def __post_init__(self) -> None:
        if self.spread_steps is not None and self.spread_steps != "auto" and not (
                isinstance(self.spread_steps, int) and not isinstance(self.spread_steps, bool) and self.spread_steps >= 1):
            raise CollidabilityError(f"safety.lookahead.spread_steps must be an integer >= 1, 'auto' or None, got "
                                     f"{self.spread_steps!r}")
        if self.concurrent and self.spread_steps is not None:
            raise CollidabilityError(f"safety.lookahead: concurrent runs each prediction whole in a worker process; "
                                     f"leave spread_steps unset (got {self.spread_steps!r})")
        for name in ("horizon", "check_period", "resume_check_period", "hold_damping"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise CollidabilityError(f"safety.lookahead.{name} must be finite and > 0, got {value}")
        if self.prediction_dt is not None and not (np.isfinite(self.prediction_dt) and self.prediction_dt > 0):
            raise CollidabilityError(f"safety.lookahead.prediction_dt must be > 0 s or None, got {self.prediction_dt}")
        if not (np.isfinite(self.switch_clearance) and np.isfinite(self.resume_clearance)):
            raise CollidabilityError("safety.lookahead: switch_clearance and resume_clearance must be finite")
        if self.resume_clearance < self.switch_clearance:
            raise CollidabilityError(f"safety.lookahead.resume_clearance ({self.resume_clearance} m) must be >= "
                                     f"switch_clearance ({self.switch_clearance} m)")
        if self.prediction_dt is not None and self.prediction_dt > self.horizon:
            raise CollidabilityError(f"safety.lookahead.prediction_dt ({self.prediction_dt} s) must be <= horizon "
                                     f"({self.horizon} s): the prediction would take no step")
