"""The config reference, generated from the pydantic schema of :mod:`.config`.

:func:`config_keys` walks :class:`~collidability.experiment.config.ExperimentConfig` into one
row per key (its YAML path, type, default and meaning) and :func:`config_reference` renders them
as the documentation's config page. A key's meaning is its attribute docstring in the schema; the
safety filter's and the look-ahead's keys take theirs from the ``Attributes`` sections of
:class:`~collidability.control.safety_settings.SafetySettings` and
:class:`~collidability.control.lookahead.LookaheadSettings`, whose defaults they are.
"""

from __future__ import annotations

import inspect
import re
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from ..control.lookahead_settings import LookaheadSettings
from ..control.safety_settings import SafetySettings
from .config import ExperimentConfig, LookaheadConfig, SafetyConfig
from .outputs import table_cell

#: the schema models whose keys are documented by a settings dataclass
_SETTINGS_DOCS: dict[type, type] = {SafetyConfig: SafetySettings, LookaheadConfig: LookaheadSettings}
_OWN_KEYS: dict[tuple[type, str], str] = {(SafetyConfig, "enabled"): "Run the safety filter (or `--safety` on the command line).",
             (SafetyConfig, "lookahead"): "The look-ahead supervisor around the filter.",
             (SafetyConfig, "workspace"): "A box a point of the arm stays inside (rows of kind `workspace`); "
                                          "null: none."}


@dataclass(frozen=True)
class ConfigKey:
    """One key of the YAML schema: ``path`` like ``controller.safety.horizon`` (``[]`` for a list
    item, ``<name>`` for a mapping's key, ``{type: x}`` for one choice of a tagged union)."""

    path: str
    type: str
    default: str
    meaning: str


def attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` section of a Google-style class docstring, by attribute name, each
    description joined into one line."""
    doc = inspect.getdoc(cls) or ""
    section = doc.split("Attributes:", 1)[1] if "Attributes:" in doc else ""
    out: dict[str, str] = {}
    name = None
    for line in section.splitlines():
        match = re.match(r"    (\w+): (.*)", line)
        if match:
            name = match.group(1)
            out[name] = match.group(2).strip()
        elif name and line.startswith("        "):
            out[name] += " " + line.strip()
        elif line.strip() and not line.startswith(" "):
            break
    return out


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation holds (through lists, dicts, unions and Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def _is_vec3(metadata: Any) -> bool:
    """Whether constraints (annotated-types' or a FieldInfo's) fix a list's length to 3."""
    flat = [c for m in metadata for c in (getattr(m, "metadata", None) or [m])]
    return {getattr(c, "min_length", None) for c in flat} >= {3} and {getattr(c, "max_length", None) for c in flat} >= {3}


def type_name(annotation: Any) -> str:
    """A short, readable name of a field's type."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return "[x, y, z]" if _is_vec3(annotation.__metadata__) else type_name(args[0])
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in args)
    if origin in (typing.Union, types.UnionType):
        return " \\| ".join(dict.fromkeys(type_name(a) for a in args))
    if origin is list:
        return f"list[{type_name(args[0])}]"
    if origin is dict:
        return f"dict[{type_name(args[0])}, {type_name(args[1])}]"
    if annotation is type(None):
        return "null"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return getattr(annotation, "__name__", str(annotation))


def _default(field: Any) -> str:
    if field.default is PydanticUndefined and field.default_factory is None:
        return "required"
    value = field.get_default(call_default_factory=True)
    if isinstance(value, BaseModel):
        return "(the keys below)"
    if value is None:
        return "null"
    if value == "":
        return '`""`'
    if isinstance(value, bool):
        return str(value).lower()
    return f"`{value}`" if value != {} and value != [] else f"`{value!r}`"


def config_keys(model: type[BaseModel] = ExperimentConfig, prefix: str = "") -> list[ConfigKey]:
    """Every key of ``model``, depth first, in the schema's order; leaves out fields excluded
    from YAML (``source``)."""
    rows: list[ConfigKey] = []
    settings_docs = attribute_docs(_SETTINGS_DOCS[model]) if model in _SETTINGS_DOCS else {}
    for name, field in model.model_fields.items():
        if field.exclude:
            continue
        path = f"{prefix}{name}"
        meaning = field.description or _OWN_KEYS.get((model, name)) or settings_docs.get(name, "")
        shown = "[x, y, z]" if _is_vec3(field.metadata) else type_name(field.annotation)
        rows.append(ConfigKey(path, shown, _default(field), table_cell(meaning)))
        models = _models_in(field.annotation)
        origin = typing.get_origin(field.annotation)
        item = "[]" if origin is list else ".<name>" if origin is dict else ""
        tagged = len(models) > 1
        for sub in models:
            tag = ""
            if tagged:
                (choice,) = typing.get_args(sub.model_fields["type"].annotation)
                tag = f"{{type: {choice}}}"
            rows.extend(config_keys(sub, f"{path}{item}{tag}."))
    return rows


def config_reference() -> str:
    """The config page: one table of every key."""
    lines = ["# Config reference", "",
             "Every key of an experiment YAML, generated from the schema (`collidability.experiment.config`), "
             "so this page is the code's. `[]` marks a list item, `<name>` a mapping's key, and "
             "`{type: x}` the keys of one choice of `type`. Unknown keys, wrong types and bad values are "
             "refused together, each by its key path; `configs/` has complete examples.", "",
             "| key | type | default | meaning |", "|---|---|---|---|"]
    for key in config_keys():
        lines.append(f"| `{key.path}` | {key.type} | {key.default} | {key.meaning} |")
    return "\n".join(lines) + "\n"
