"""The resumable state of an SB3 off-policy algorithm as plain data (no pickle).

SB3's own ``model.save`` and ``save_replay_buffer`` pickle (``model.save``'s data section is
cloudpickled, the replay buffer is a pickle of the whole object). :func:`off_policy_state`
returns instead a tree that :func:`sb3_initsets.common.serialization.save` can store:

- ``policy``: the policy's ``state_dict`` (online and target networks, noisy-layer buffers),
- ``optimizer``: the policy optimizer's ``state_dict``,
- ``counters``: every plain scalar attribute of the algorithm (``num_timesteps``,
  ``_n_updates``, ``_n_calls``, ``exploration_rate``, ``_current_progress_remaining``, ...),
- ``replay``: the replay buffer's attributes, walked generically: arrays (only the filled rows
  of per-transition arrays), dicts/lists of arrays, plain scalars, numpy generators and nested
  helper objects of this package (e.g. the prioritized buffer's :class:`SumTree`).

:func:`load_off_policy_state` restores it into an algorithm built with the same settings:
arrays are copied in place (so views of them, such as a sum tree's row views, stay valid).
Anything else (environments, spaces, devices, schedules, which the constructor rebuilds from
the settings) is left as constructed. Arrays that are views of other arrays are not stored:
they come back through the array they view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

__all__ = ["off_policy_state", "load_off_policy_state", "object_state", "load_object_state"]

_PLAIN = (bool, int, float, str, type(None), np.generic)
_SKIP_MODEL = {"verbose", "device", "policy_class", "_vec_normalize_env", "tensorboard_log"}


def _is_plain(v: Any) -> bool:
    return isinstance(v, _PLAIN) and not (isinstance(v, np.generic) and v.dtype.kind not in "biuf")


def _walkable(v: Any) -> bool:
    """Helper objects whose attributes are state (this package's classes, e.g. SumTree)."""
    mod = type(v).__module__ or ""
    return mod.startswith("sb3_initsets") and hasattr(v, "__dict__")


def _array_value(v: Any, rows: int | None, n: int | None) -> Any:
    if isinstance(v, np.ndarray):
        if v.base is not None and isinstance(v.base, np.ndarray):
            return _SKIPPED  # a view: restored through the array it views
        if v.dtype.hasobject:
            return _SKIPPED
        if rows is not None and n is not None and v.ndim >= 1 and v.shape[0] == rows:
            return v[:n]
        return v
    if isinstance(v, dict) and v and all(isinstance(x, np.ndarray) for x in v.values()):
        out = {k: _array_value(x, rows, n) for k, x in v.items()}
        return _SKIPPED if any(x is _SKIPPED for x in out.values()) else out
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, np.ndarray) for x in v):
        out = [_array_value(x, rows, n) for x in v]
        return _SKIPPED if any(x is _SKIPPED for x in out) else out
    return _SKIPPED


class _Skipped:
    pass


_SKIPPED = _Skipped()


def object_state(obj: Any, *, rows: int | None = None, n: int | None = None) -> dict[str, Any]:
    """Plain state of ``obj``'s attributes (arrays, scalars, generators, nested helpers).

    ``rows``/``n``: arrays whose first dim is ``rows`` are stored as their first ``n`` rows
    only (a replay buffer's unfilled tail is all zeros).
    """
    out: dict[str, Any] = {}
    for k, v in vars(obj).items():
        if _is_plain(v):
            out[k] = v
        elif isinstance(v, np.random.Generator):
            out[k] = {"$generator": v.bit_generator.state}
        elif _walkable(v):
            out[k] = {"$object": object_state(v)}
        else:
            a = _array_value(v, rows, n)
            if a is not _SKIPPED:
                out[k] = a
    return out


def _restore_array(cur: Any, saved: np.ndarray) -> Any:
    """Copy ``saved`` into ``cur`` in place when it fits (zeroing the rest); else return it."""
    if isinstance(cur, np.ndarray) and cur.dtype == saved.dtype and cur.ndim == saved.ndim:
        if cur.shape == saved.shape:
            np.copyto(cur, saved)
            return cur
        if cur.shape[1:] == saved.shape[1:] and saved.shape[0] <= cur.shape[0]:
            cur[: len(saved)] = saved
            cur[len(saved) :] = 0
            return cur
    return np.array(saved)


def load_object_state(obj: Any, state: dict[str, Any]) -> None:
    """Restore what :func:`object_state` returned into ``obj`` (built with the same settings)."""
    for k, v in state.items():
        cur = getattr(obj, k, None)
        if isinstance(v, dict) and "$generator" in v:
            if isinstance(cur, np.random.Generator):
                cur.bit_generator.state = v["$generator"]
            else:
                bg = getattr(np.random, v["$generator"]["bit_generator"])()
                bg.state = v["$generator"]
                setattr(obj, k, np.random.Generator(bg))
        elif isinstance(v, dict) and "$object" in v:
            if cur is None:
                raise ValueError(
                    f"{type(obj).__name__}.{k} is None here but holds a "
                    "saved object: build the model with the settings it was saved with"
                )
            load_object_state(cur, v["$object"])
        elif isinstance(v, np.ndarray):
            setattr(obj, k, _restore_array(cur, v))
        elif isinstance(v, dict):
            cur = cur if isinstance(cur, dict) else {}
            setattr(obj, k, {key: _restore_array(cur.get(key), a) for key, a in v.items()})
        elif isinstance(v, list) and v and isinstance(v[0], np.ndarray):
            cur_l = list(cur) if isinstance(cur, (list, tuple)) else [None] * len(v)
            if len(cur_l) != len(v):
                cur_l = [None] * len(v)
            new = [_restore_array(c, a) for c, a in zip(cur_l, v)]
            if not all(c is a for c, a in zip(cur_l, new)):
                setattr(obj, k, type(cur)(new) if isinstance(cur, tuple) else new)
        else:
            setattr(obj, k, v)


def off_policy_state(model: OffPolicyAlgorithm, *, include_replay: bool = True) -> dict[str, Any]:
    """Everything needed to continue training ``model`` exactly (see the module docstring).

    The global RNGs (``random``, ``np.random``, torch) are the caller's: an experiment stores
    them once for all of its components.
    """
    counters = {k: v for k, v in vars(model).items() if _is_plain(v) and k not in _SKIP_MODEL}
    state: dict[str, Any] = {
        "algorithm": type(model).__name__,
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "counters": counters,
        "replay": None,
    }
    buf = getattr(model, "replay_buffer", None)
    if include_replay and buf is not None:
        size = buf.buffer_size
        filled = size if buf.full else buf.pos
        state["replay"] = {
            "class": type(buf).__name__,
            "attrs": object_state(buf, rows=size, n=filled),
        }
    return state


def load_off_policy_state(model: OffPolicyAlgorithm, state: dict[str, Any]) -> None:
    """Restore :func:`off_policy_state` into ``model``, built with the settings it was saved with.

    Raises:
        ValueError: the state belongs to another algorithm or buffer class.
    """
    if state.get("algorithm") != type(model).__name__:
        raise ValueError(
            f"the saved state is of a {state.get('algorithm')}, not a {type(model).__name__}"
        )
    model.policy.load_state_dict(state["policy"])
    model.policy.optimizer.load_state_dict(state["optimizer"])
    for k, v in state["counters"].items():
        setattr(model, k, v)
    r = state["replay"]
    if r is not None:
        buf = model.replay_buffer
        if r["class"] != type(buf).__name__:
            raise ValueError(
                f"the saved replay is a {r['class']}, this model's is a {type(buf).__name__}"
            )
        load_object_state(buf, r["attrs"])
