"""The variant names of ``compare`` columns and sweep runs: a measure, optionally with the safety filter
(``+safety``, ``+safety_task``) and its look-ahead (``+lookahead``), or the escape check (``escape``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

MEASURES = ("collidability", "min_distance", "none")
SAFETY_SUFFIX = "+safety"
SAFETY_TASK_SUFFIX = "+safety_task"
LOOKAHEAD_SUFFIX = "+lookahead"
ESCAPE = "escape"


@dataclass(frozen=True)
class Variant:
    """What one column of ``compare`` or one run of a sweep runs.

    ``<measure>`` is the paper's law alone; ``<measure>+safety`` adds the safety filter (with the
    config's priority), ``<measure>+safety_task`` with ``priority: task``; either followed by
    ``+lookahead`` adds the look-ahead supervisor (:mod:`collidability.control.lookahead`);
    ``escape`` is the escape check: no task (hold still), the filter on with ``priority: safety``.
    """

    measure: str
    safety: bool = False
    priority: str | None = None  # overrides controller.safety.priority
    escape: bool = False
    lookahead: bool | None = None  # overrides controller.safety.lookahead.enabled


def parse_variant(name: str) -> Variant:
    """The :class:`Variant` a name stands for; :class:`ConfigError` on an unknown one."""
    if name == ESCAPE:
        return Variant("none", True, "safety", True)
    base, lookahead = (name[: -len(LOOKAHEAD_SUFFIX)], True) if name.endswith(LOOKAHEAD_SUFFIX) else (name, None)
    for suffix, priority in ((SAFETY_TASK_SUFFIX, "task"), (SAFETY_SUFFIX, None)):
        if base.endswith(suffix):
            variant = Variant(base[: -len(suffix)], True, priority, lookahead=lookahead)
            break
    else:
        variant = Variant(base, lookahead=lookahead)
    if variant.measure not in MEASURES or (lookahead and not variant.safety):
        raise ConfigError(f"unknown measure {name!r}; valid choices: {list(MEASURES)}, each optionally with "
                          f"{SAFETY_SUFFIX!r} (the safety filter on) or {SAFETY_TASK_SUFFIX!r} (on, priority "
                          f"task), either of them optionally followed by {LOOKAHEAD_SUFFIX!r} (the look-ahead "
                          f"supervisor), or {ESCAPE!r} (the escape check)")
    return variant
