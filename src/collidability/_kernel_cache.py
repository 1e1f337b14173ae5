"""Numba's on-disk cache of the package's kernels, kept in step with their sources.

numba's ``cache=True`` checks each cached kernel against its own source file only. A kernel that
calls or inlines a kernel from another module (the compiled loop calls nearly all of them) keeps
its cached machine code when only that other module changes, and then runs the old code. An
edited checkout can thus run stale kernels without an error. :func:`refresh_stale_caches`, run
when the package is imported, prevents that: when any kernel module's source differs from the
digest stamped beside the caches, it deletes the package's numba cache files, and the next call
compiles afresh. An installed package is not edited in place, so there this costs one hash of
the kernel sources per import (about a millisecond).

:func:`compiled_overload` is the other side of numba's dispatch: the machine code of one typed
overload, called without typing the arguments again (:func:`call_cached` keeps them per key).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

STAMP = "collidability-kernels.sha256"


def kernel_sources(root: Path) -> list[Path]:
    """The package's modules that define numba kernels, sorted."""
    return sorted(p for p in root.rglob("*.py") if "from numba import" in p.read_text(encoding="utf-8"))


def refresh_stale_caches(root: Path | None = None) -> bool:
    """Delete the numba cache files under ``root`` (default: this package) if the kernel
    sources changed since the last call; returns whether it deleted. Best effort: a read-only
    install is left as it is."""
    root = Path(__file__).parent if root is None else root
    digest = hashlib.sha256()
    for path in kernel_sources(root):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    stamp = root / "__pycache__" / STAMP
    try:
        if stamp.read_text() == digest.hexdigest():
            return False
    except OSError:
        pass
    for cached in [*root.rglob("__pycache__/*.nbi"), *root.rglob("__pycache__/*.nbc")]:
        try:
            cached.unlink()
        except OSError:
            pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=stamp.parent, prefix=STAMP, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(digest.hexdigest())
        os.replace(tmp, stamp)
    except OSError:
        pass
    return True


def compiled_overload(dispatcher, arguments: tuple) -> Callable:
    """The compiled overload of numba ``dispatcher`` for the types of ``arguments`` (after a call
    with them), or the dispatcher itself where numba does not expose it. Calling the overload skips
    the dispatcher's typing of every argument: 18 us of a ``run_steps`` call with its named bundles
    (benchmarks/README.md, session 18). The caller keeps every argument's type: same arrays, same
    scalar types."""
    try:
        signature = tuple(dispatcher.typeof_pyval(a) for a in arguments)
        return dispatcher.overloads[signature].entry_point
    except (AttributeError, KeyError, TypeError):
        return dispatcher


def call_cached(dispatcher, runners: dict, key: object, arguments: tuple):
    """``dispatcher(*arguments)``, by its compiled overload once ``runners`` holds it under ``key``
    (:func:`compiled_overload`): the first call per key types the arguments and stores the
    overload. The caller keeps each key's argument types."""
    runner = runners.get(key)
    if runner is None:
        out = dispatcher(*arguments)
        runners[key] = compiled_overload(dispatcher, arguments)
        return out
    return runner(*arguments)
