"""A griffe extension for the API reference: the docstrings' reST markup, read as Markdown.

The docstrings are written for ``help()`` and Sphinx-style readers: ``:class:`~a.B```, ``:func:``,
``:meth:``, ``:attr:``, ``:data:``, ``:mod:`` roles and double backticks. mkdocstrings renders
Markdown, where those show as written; this turns each role into a code span of the name (the
last dotted part under ``~``) and double backticks into single ones.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|func|meth|attr|data|mod|exc|obj):`(~?)([^`]+)`")


def markdown(text: str) -> str:
    """``text`` with reST roles and double backticks as Markdown code spans."""
    text = ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)
    return text.replace("``", "`")


class ReSTRoles(griffe.Extension):
    """Rewrites every docstring with :func:`markdown` as griffe loads it."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
