"""Convert files written by earlier releases (torch pickles) to the pickle-free format.

This is the only place the library still unpickles, and only when asked with ``trust=True``
(``initsets convert FILE --trust``): unpickling runs whatever code the file names, so convert
only files whose source you trust. Saved IVFs, initiation classifiers, initiation learners and
the classifier callback's ``save_path`` files are converted; run folders of the accuracy
experiment are not (their SB3 parts are cloudpickled): rerun those with ``--no-resume``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from sb3_initsets.common.serialization import FormatError, read_header, save

__all__ = ["convert", "KINDS"]

# the "format" tag of each earlier release's state -> the kind it is saved as now
KINDS = {
    "sb3_initsets.IVF/1": "sb3_initsets.IVF",
    "sb3_initsets.InitiationClassifier/1": "sb3_initsets.InitiationClassifier",
    "sb3_initsets.InitiationLearner/1": "sb3_initsets.InitiationLearner",
}


def _kind(state: Any, path: Path) -> str:
    if isinstance(state, dict):
        tag = state.get("format")
        if tag in KINDS:
            return KINDS[tag]
        if set(state) == {"classifiers", "n_rollouts"}:
            return "sb3_initsets.InitiationClassifierCallback"
    raise FormatError(
        f"{path} holds {type(state).__name__} data that is not a saved IVF, classifier, "
        "learner or classifier-callback state; nothing was converted"
    )


def convert(path: str | os.PathLike, *, trust: bool, out: str | os.PathLike | None = None) -> str:
    """Rewrite the pickle file ``path`` without pickle; returns a one-line report.

    Args:
        path: a file written by ``save`` of an earlier release.
        trust: must be True: loading a pickle runs the code it names.
        out: where to write (None: ``path`` itself; the original is kept as
            ``<path>.pickle-backup``).

    Raises:
        PermissionError: ``trust`` is not set. FormatError: not a file this can convert.
    """
    path = Path(path)
    if not trust:
        raise PermissionError(
            f"converting {path} unpickles it, which runs any code it holds: pass --trust "
            "(trust=True) if you trust its source"
        )
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        header = read_header(path)
    except FormatError:
        header = None
    if header is not None:
        return f"{path}: already a pickle-free {header['kind']} file; nothing to do"
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)  # the one unpickle
    except Exception as e:  # noqa: BLE001  (any failure means: not a file we can convert)
        raise FormatError(
            f"{path} cannot be read as a torch pickle ({e}); nothing converted"
        ) from e
    kind = _kind(state, path)
    if kind == "sb3_initsets.InitiationLearner":
        state["config"] = dict(state["config"])
    target = Path(out) if out is not None else path
    if target == path:
        backup = path.with_name(path.name + ".pickle-backup")
        os.replace(path, backup)
        try:
            size = save(target, state, kind=kind)
        except BaseException:
            os.replace(backup, path)
            raise
        return (
            f"{path}: converted to a pickle-free {kind} file ({size} bytes); original in {backup}"
        )
    size = save(target, state, kind=kind)
    return f"{path} -> {target}: a pickle-free {kind} file ({size} bytes)"
