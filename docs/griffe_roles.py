"""A griffe extension for the API reference: the docstrings' reST markup, read as Markdown.

The docstrings are written for ``help()`` and Sphinx-style readers (``:class:`~a.B``` roles, double
backticks); mkdocstrings renders Markdown, where those show as written. Each docstring goes
through :func:`collidability.experiment.outputs.markdown`, as the generated pages' text does.
"""

from __future__ import annotations

from typing import Any

import griffe

from collidability.experiment.outputs import markdown


class ReSTRoles(griffe.Extension):
    """Rewrites every docstring with :func:`markdown` as griffe loads it."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
