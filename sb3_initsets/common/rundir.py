"""Run directories: settings, results and atomic, self-describing, pickle-free checkpoints.

Every experiment (the accuracy experiment, skill chaining, manipulation) keeps its outputs in
one :class:`RunDir`::

    <out>/config.json                       the run's settings (for people and tools)
    <out>/<results>                         whatever the experiment writes (write_text/json)
    <out>/checkpoint/LATEST                 JSON pointer to the newest complete checkpoint
    <out>/checkpoint/step-000012-<id>/      one checkpoint: meta.initsets + <part>.initsets

A checkpoint records the full settings it belongs to and the step it ends (an episode, an
iteration). Resuming compares those settings with the current ones and refuses a mismatch with
a :class:`RunMismatchError` naming each differing setting and the two ways out (another output
directory, or starting over). A checkpoint is written as a whole into a fresh folder and only
then published by replacing ``LATEST`` (an atomic rename): a reader, or a run interrupted at
any moment, sees the previous checkpoint or the new one, never a mix. Older folders and
leftovers of interrupted writes are removed after the switch.

Parts are trees for :func:`sb3_initsets.common.serialization.save` (plain data, arrays,
tensors, spaces); nothing is pickled.

Example:
    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> run = RunDir(d, {"method": "gvf", "episodes": 3}, kind="demo", extendable=("episodes",))
    >>> run.resume_step() is None
    True
    >>> size = run.write_checkpoint(2, {"state": {"x": 1}})
    >>> again = RunDir(d, {"method": "gvf", "episodes": 5}, kind="demo", extendable=("episodes",))
    >>> again.resume_step(), again.read_checkpoint()["state"]
    (2, {'x': 1})
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sb3_initsets.common.serialization import (
    CorruptFileError,
    FormatError,
    SerializationError,
    atomic_write,
    load,
    save,
)

__all__ = ["RunDir", "RunMismatchError", "CHECKPOINT_VERSION", "dir_size", "format_bytes"]

CHECKPOINT_VERSION = 1
_LATEST = "LATEST"
_META = "meta.initsets"


class RunMismatchError(ValueError):
    """The output directory holds a run that the current settings cannot continue."""


def _stage(name: str) -> None:
    """A point of the checkpoint write (tests interrupt writes here)."""


def format_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    raise AssertionError("unreachable")


def dir_size(path: str | os.PathLike) -> int:
    """Total size in bytes of the files under ``path``."""
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


class RunDir:
    """One run's output directory.

    Args:
        path: the directory (created).
        settings: every setting the run depends on, as plain data (JSON-able). Recorded in
            ``config.json`` and in each checkpoint.
        kind: the experiment's name (e.g. ``"accuracy"``); a checkpoint of another kind is
            refused.
        resume: continue from the checkpoint when there is one (False: start over; the old
            checkpoint is replaced by the first new one).
        extendable: settings that may differ on resume (e.g. ``episodes``: asking for more
            continues the run).
        resume_hint: how the user starts over, quoted in errors (e.g. ``"--no-resume"``).
        out_hint: how the user picks another directory (e.g. ``"--out"``).

    Raises:
        RunMismatchError: the checkpoint belongs to other settings, another kind, or an
            earlier release's pickle layout.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        settings: Mapping[str, Any],
        *,
        kind: str,
        resume: bool = True,
        extendable: Iterable[str] = (),
        resume_hint: str = "resume=False",
        out_hint: str = "another output directory",
    ) -> None:
        self.path = Path(path)
        self.settings = json.loads(json.dumps(dict(settings)))  # plain data, as it will read back
        self.kind = kind
        self.extendable = tuple(extendable)
        self.resume_hint, self.out_hint = resume_hint, out_hint
        self.ck_root = self.path / "checkpoint"
        self.last_write_s: float | None = None
        self.last_size: int | None = None
        self._meta: dict[str, Any] | None = None
        self.path.mkdir(parents=True, exist_ok=True)
        if resume:
            self._meta = self._read_meta()
            if self._meta is not None:
                self._check_settings(self._meta)

    # -- reading --------------------------------------------------------------------------
    def _ways_out(self) -> str:
        return f"pass {self.out_hint} to keep it, or {self.resume_hint} to start over here"

    def _current_dir(self) -> Path | None:
        latest = self.ck_root / _LATEST
        if not latest.exists():
            if (self.ck_root / "state.pkl").exists():
                raise RunMismatchError(
                    f"{self.ck_root} was written by an earlier initsets release (pickle files, "
                    f"which this release does not read); {self._ways_out()}"
                )
            return None
        try:
            ptr = json.loads(latest.read_text())
            d = self.ck_root / ptr["dir"]
        except (ValueError, KeyError, TypeError) as e:
            raise CorruptFileError(
                f"{latest} is damaged: delete {self.ck_root} (the run restarts), or "
                f"{self._ways_out()}"
            ) from e
        if not (d / _META).exists():
            raise CorruptFileError(
                f"{latest} points to {d}, which is missing: delete {self.ck_root} (the run "
                f"restarts), or {self._ways_out()}"
            )
        return d

    def _read_meta(self) -> dict[str, Any] | None:
        d = self._current_dir()
        if d is None:
            return None
        try:
            meta = load(d / _META, kind="initsets.checkpoint", kind_version=CHECKPOINT_VERSION)
        except FormatError as e:
            raise RunMismatchError(f"{e}; {self._ways_out()}") from e
        meta["dir"] = d
        return meta

    def _check_settings(self, meta: dict[str, Any]) -> None:
        if meta["kind"] != self.kind:
            raise RunMismatchError(
                f"{self.path} holds a {meta['kind']!r} run, not a {self.kind!r} run; "
                f"{self._ways_out()}"
            )
        old, new = meta["settings"], self.settings
        diff = [
            k
            for k in sorted(set(old) | set(new))
            if k not in self.extendable and old.get(k, "<unset>") != new.get(k, "<unset>")
        ]
        if diff:
            what = ", ".join(
                f"{k}: {_short(old.get(k, '<unset>'))} there, {_short(new.get(k, '<unset>'))} now"
                for k in diff
            )
            raise RunMismatchError(
                f"{self.path} holds a checkpoint of a run with other settings ({what}); "
                f"{self._ways_out()}"
            )

    def resume_step(self) -> int | None:
        """The step the checkpoint ends, when resuming (None: start from scratch)."""
        return None if self._meta is None else int(self._meta["step"])

    @property
    def checkpoint_settings(self) -> dict[str, Any] | None:
        """The settings recorded in the checkpoint being resumed."""
        return None if self._meta is None else dict(self._meta["settings"])

    def read_checkpoint(self, *, device: Any = None) -> dict[str, Any]:
        """All parts of the checkpoint being resumed, ``{name: tree}``."""
        if self._meta is None:
            raise FileNotFoundError(f"{self.path} has no checkpoint to resume")
        d = self._meta["dir"]
        parts = {}
        for name in self._meta["parts"]:
            try:
                parts[name] = load(
                    d / f"{name}.initsets",
                    kind=f"initsets.checkpoint.{self.kind}.{name}",
                    kind_version=CHECKPOINT_VERSION,
                    device=device,
                )
            except (SerializationError, FileNotFoundError) as e:
                raise CorruptFileError(
                    f"{e}\n(the checkpoint in {d} cannot be resumed: delete {self.ck_root} "
                    f"to restart, or {self._ways_out()})"
                ) from e
        return parts

    # -- writing --------------------------------------------------------------------------
    def write_checkpoint(self, step: int, parts: Mapping[str, Any]) -> int:
        """Write a complete checkpoint that ends at ``step`` and publish it; returns bytes."""
        t0 = time.perf_counter()
        self.ck_root.mkdir(parents=True, exist_ok=True)
        name = f"step-{step:06d}-{secrets.token_hex(3)}"
        tmp = self.ck_root / f".{name}.tmp"
        tmp.mkdir()
        size = 0
        for part, tree in parts.items():
            size += save(
                tmp / f"{part}.initsets",
                tree,
                kind=f"initsets.checkpoint.{self.kind}.{part}",
                kind_version=CHECKPOINT_VERSION,
            )
            _stage(f"part:{part}")
        meta = {"kind": self.kind, "settings": self.settings, "step": int(step)}
        meta["parts"] = list(parts)
        size += save(tmp / _META, meta, kind="initsets.checkpoint", kind_version=CHECKPOINT_VERSION)
        _stage("meta")
        os.replace(tmp, self.ck_root / name)
        _stage("renamed")
        ptr = json.dumps({"dir": name, "step": int(step), "kind": self.kind}).encode()
        atomic_write(self.ck_root / _LATEST, lambda f: f.write(ptr))
        _stage("published")
        self._clean(keep=name)
        self._meta = {**meta, "dir": self.ck_root / name}
        self.last_write_s, self.last_size = time.perf_counter() - t0, size
        return size

    def _clean(self, keep: str) -> None:
        for p in self.ck_root.iterdir():
            if p.name in (keep, _LATEST):
                continue
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            elif p.name in ("state.pkl", "learner.pt", "decisions.npz") or p.suffix in (
                ".tmp",
                ".zip",
                ".replay",
            ):
                p.unlink(missing_ok=True)  # an earlier release's layout, replaced by this one

    def write_text(self, name: str, text: str) -> None:
        """Write a result file atomically (readers never see half of it)."""
        data = text.encode()
        atomic_write(self.path / name, lambda f: f.write(data))

    def write_json(self, name: str, obj: Any) -> None:
        self.write_text(name, json.dumps(obj, indent=1))

    def write_config(self) -> None:
        """``config.json``: the settings, for people and tools (checkpoints keep their own)."""
        self.write_json("config.json", self.settings)


def _short(v: Any) -> str:
    s = json.dumps(v)
    return s if len(s) <= 60 else s[:57] + "..."
