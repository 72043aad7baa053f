"""Errors raised by gym_options, and helpers that make their messages actionable."""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Iterable
from types import ModuleType

from gymnasium.error import DependencyNotInstalled

__all__ = ["Error", "suggest", "require"]

#: packages that import mujoco (and so fix its OpenGL backend) when imported.
_MUJOCO_USERS = frozenset({"mujoco", "robosuite", "gymnasium_robotics"})


class Error(Exception):
    """Base class of gym_options' own errors (bad values raise ValueError/TypeError subclasses too)."""


def suggest(name: str, choices: Iterable[str]) -> str:
    """Return a ' Did you mean ...?' hint for ``name`` among ``choices`` (empty if none is close)."""
    close = difflib.get_close_matches(name, list(choices), n=3, cutoff=0.5)
    if not close:
        return ""
    return " Did you mean " + " or ".join(repr(c) for c in close) + "?"


def reject_unknown(
    names: Iterable[str], allowed: Iterable[str], what: str, accepts: str = "supported:"
) -> None:
    """Raise ValueError on the first of ``names`` not in ``allowed``, quoting them and any close
    match: ``Unknown {what} 'x'; {accepts} [...].`` (e.g. reset options, view names)."""
    allowed = list(allowed)
    unknown = [k for k in names if k not in allowed]
    if unknown:
        raise ValueError(
            f"Unknown {what} {unknown[0]!r}; {accepts} {allowed}.{suggest(unknown[0], allowed)}"
        )


def require(module: str, extra: str) -> ModuleType:
    """Import ``module`` or raise DependencyNotInstalled naming the pip extra that provides it.

    Before the first import of a MuJoCo-based package, picks the OpenGL backend
    (:func:`gym_options.rendering.select_gl_backend`): mujoco reads ``MUJOCO_GL`` only once.
    """
    if module.split(".")[0] in _MUJOCO_USERS:
        from gym_options.rendering import select_gl_backend

        select_gl_backend()
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise DependencyNotInstalled(
            f"{module} is required for this feature and is not installed; "
            f'run pip install "initsets[{extra}]"'
        ) from e
