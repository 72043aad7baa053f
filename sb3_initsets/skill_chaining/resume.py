"""Checkpoints of a RobustDSC run: save, check the settings, load and continue exactly.

A checkpoint is a folder with ``state.pt``: one ``torch.save`` of plain data (dicts, lists,
numbers, strings and tensors; numpy arrays travel as tensors), so it loads with
``torch.load(weights_only=True)``: nothing in it is unpickled as code. The folder is written
beside the old one and renamed into place, so an interrupted save leaves the previous
checkpoint intact. The settings the run was started with are stored in it; resuming with
other settings is refused, naming the first that differs.

This is the one function pair (:func:`save` / :func:`load`) the run directory uses; the
project's shared run-directory mechanism can replace it without touching the algorithm.

Functions:
    save, load, exists, to_plain, from_plain.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_initsets.learners.ivf import IVF
from sb3_initsets.skill_chaining.dsc import RobustDSC

__all__ = ["save", "load", "exists", "to_plain", "from_plain", "FORMAT"]

FORMAT = "sb3_initsets.RobustDSC/1"
_ND = "__ndarray__"


def to_plain(x: Any) -> Any:
    """numpy arrays -> tagged tensors, numpy scalars -> Python numbers, tuples -> lists."""
    if isinstance(x, np.ndarray):
        return {_ND: th.from_numpy(np.ascontiguousarray(x).copy())}
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {k: to_plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_plain(v) for v in x]
    return x


def from_plain(x: Any) -> Any:
    """Inverse of :func:`to_plain` (tuples come back as lists)."""
    if isinstance(x, dict):
        if set(x) == {_ND}:
            return x[_ND].numpy()
        return {k: from_plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [from_plain(v) for v in x]
    return x


def exists(path: str | os.PathLike) -> bool:
    return (Path(path) / "state.pt").is_file()


def _np_global_state() -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"name": name, "keys": keys, "pos": pos, "has_gauss": has_gauss, "cached": cached}


def _state(dsc: RobustDSC) -> dict[str, Any]:
    m = dsc.agent.model
    buf = m.replay_buffer
    n = buf.buffer_size if buf.full else buf.pos
    chain = []
    for o in dsc.chain.options:
        c = o.classifier
        chain.append(
            {
                "name": o.name,
                "parent": o.parent,
                "successes": o.successes,
                "rollouts": o.rollouts,
                "goal_hits": o.goal_hits,
                "net": c.net.state_dict(),
                "optimizer": c.optimizer.state_dict(),
                "trained": c.trained,
                "n_fits": c.n_fits,
                "rng": c.rng.bit_generator.state,
                "positives": c.positives.state(),
                "negatives": c.negatives.state(),
            }
        )
    ivf = dsc.ivf.state_dict()
    ivf.pop("spaces")
    return {
        "policy": m.policy.state_dict(),
        "actor_optimizer": m.actor.optimizer.state_dict(),
        "critic_optimizer": m.critic.optimizer.state_dict(),
        "model_n_updates": m._n_updates,
        "replay": {
            "observations": buf.observations[:n],
            "next_observations": buf.next_observations[:n],
            "actions": buf.actions[:n],
            "rewards": buf.rewards[:n],
            "dones": buf.dones[:n],
            "timeouts": buf.timeouts[:n],
            "pos": buf.pos,
            "full": buf.full,
        },
        "agent": {"rng": dsc.agent.rng.bit_generator.state, "n_updates": dsc.agent.n_updates,
                  "credit": dsc.agent._credit},
        "ivf": ivf,
        "chain": chain,
        "dsc": {
            "episodes": dsc.episodes,
            "total_steps": dsc.total_steps,
            "global_hits": dsc._global_hits,
            "rng": dsc.rng.bit_generator.state,
            "domain_rng": dsc.domain.np_random.bit_generator.state,  # type: ignore[attr-defined]
            "eval_domain_rng": dsc.eval_domain.np_random.bit_generator.state,  # type: ignore[attr-defined]
        },
        "torch_rng": th.get_rng_state(),
        "numpy_global_rng": _np_global_state(),
    }


def save(
    dsc: RobustDSC, path: str | os.PathLike, settings: dict[str, Any], rows: list[dict[str, Any]]
) -> None:
    """Write the run's full state, its ``settings`` and its log ``rows`` to folder ``path``."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    payload = {"format": FORMAT, "settings": settings, "rows": rows, "state": _state(dsc)}
    th.save(to_plain(payload), tmp / "state.pt")
    old = path.with_name(path.name + ".old")
    if path.exists():
        if old.exists():
            shutil.rmtree(old)
        os.replace(path, old)
    os.replace(tmp, path)
    if old.exists():
        shutil.rmtree(old)


def _first_difference(a: Any, b: Any, where: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else k)
            if d:
                return d
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        a, b = list(a), list(b)
    return None if a == b else f"{where}: checkpoint has {a!r}, this run asks for {b!r}"


def load(dsc: RobustDSC, path: str | os.PathLike, settings: dict[str, Any]) -> list[dict]:
    """Restore ``dsc`` (freshly built with the same settings) from folder ``path``; returns
    the log rows saved with it.

    Raises:
        ValueError: not a RobustDSC checkpoint, or ``settings`` differ from the checkpoint's.
    """
    p = Path(path) / "state.pt"
    payload = from_plain(th.load(p, weights_only=True))
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{os.fspath(p)!r} is not a RobustDSC checkpoint ({FORMAT})")
    diff = _first_difference(payload["settings"], from_plain(to_plain(settings)))
    if diff:
        raise ValueError(
            f"cannot resume {os.fspath(path)!r} with other settings ({diff}); use a new --out "
            "directory or the original settings"
        )
    st = payload["state"]
    m = dsc.agent.model
    m.policy.load_state_dict(st["policy"])
    m.actor.optimizer.load_state_dict(st["actor_optimizer"])
    m.critic.optimizer.load_state_dict(st["critic_optimizer"])
    m._n_updates = int(st["model_n_updates"])
    buf, r = m.replay_buffer, st["replay"]
    n = len(r["rewards"])
    for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        getattr(buf, k)[:n] = r[k]
    buf.pos, buf.full = int(r["pos"]), bool(r["full"])
    dsc.agent.rng.bit_generator.state = st["agent"]["rng"]
    dsc.agent.n_updates = int(st["agent"]["n_updates"])
    dsc.agent._credit = float(st["agent"]["credit"])
    ivf = dict(st["ivf"])
    ivf["kwargs"] = {k: tuple(v) if isinstance(v, list) else v for k, v in ivf["kwargs"].items()}
    ivf["spaces"] = (dsc.observation_space, dsc.goal_space, dsc.action_space)
    dsc.ivf = IVF.from_state_dict(ivf, policy=dsc.agent.policy_fn)
    for i, o in enumerate(st["chain"]):
        if i >= len(dsc.chain):
            dsc._add_chain_option(o["parent"])
        co = dsc.chain.options[i]
        co.successes, co.rollouts, co.goal_hits = o["successes"], o["rollouts"], o["goal_hits"]
        c = co.classifier
        c.net.load_state_dict(o["net"])
        c.optimizer.load_state_dict(o["optimizer"])
        c.trained, c.n_fits = bool(o["trained"]), int(o["n_fits"])
        c.rng.bit_generator.state = o["rng"]
        c.positives.load(o["positives"])
        c.negatives.load(o["negatives"])
    d = st["dsc"]
    dsc.episodes, dsc.total_steps, dsc._global_hits = d["episodes"], d["total_steps"], d["global_hits"]
    dsc.rng.bit_generator.state = d["rng"]
    dsc.domain.np_random.bit_generator.state = d["domain_rng"]  # type: ignore[attr-defined]
    dsc.eval_domain.np_random.bit_generator.state = d["eval_domain_rng"]  # type: ignore[attr-defined]
    th.set_rng_state(st["torch_rng"])
    g = st["numpy_global_rng"]
    np.random.set_state((g["name"], g["keys"], g["pos"], g["has_gauss"], g["cached"]))
    dsc.history = list(payload["rows"])
    return list(payload["rows"])
