"""Resumable checkpoints of a manipulation run, without pickle.

A checkpoint is one of the run directory's atomic, settings-checked checkpoints
(:class:`~sb3_initsets.common.rundir.RunDir`, kind ``"manipulation"``, step = episodes done)
with two parts: ``tensors`` (networks, optimizer states, replay and example arrays) and
``state`` (counters and RNG states), both pickle-free files of
:mod:`sb3_initsets.common.serialization`.

What it holds: TD3's networks, optimizers, update count, replay buffer and last observation;
the global numpy, torch and action-space RNGs (SB3 draws replay minibatches and exploration
noise from them); the selector's counts and RNG; the learner's success count, classifier
trajectories and last fit, and its IVF (networks, optimizer, replay, RNG); the wrapper's
episode count and the start state it had already chosen for the next episode.

Taken in ``StartSelectionCallback``'s ``after_store`` hook (after SB3 stored the episode's last
transition, before that step's gradient update), so :func:`load` runs that one update itself.

Functions:
    save, load.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th

__all__ = ["save", "load", "FORMAT"]

FORMAT = "initsets.manipulation-checkpoint/1"


def _t(a: np.ndarray) -> th.Tensor:
    return th.from_numpy(np.ascontiguousarray(a))


def _np_global_state() -> dict[str, Any]:
    name, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002  (SB3 uses it)
    return {"name": name, "keys": keys.tolist(), "pos": int(pos), "g": int(has_gauss), "c": cached}


def _set_np_global_state(st: dict[str, Any]) -> None:
    keys = np.asarray(st["keys"], np.uint32)
    np.random.set_state((st["name"], keys, st["pos"], st["g"], st["c"]))  # noqa: NPY002


def _replay(model: Any) -> tuple[dict[str, th.Tensor], dict[str, Any]]:
    rb = model.replay_buffer
    n = rb.buffer_size if rb.full else rb.pos
    names = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
    tensors = {f"replay/{k}": _t(getattr(rb, k)[:n]) for k in names}
    return tensors, {"pos": int(rb.pos), "full": bool(rb.full), "n": int(n)}


def _load_replay(model: Any, tensors: dict[str, th.Tensor], meta: dict[str, Any]) -> None:
    rb = model.replay_buffer
    n = meta["n"]
    if n > rb.buffer_size:
        raise ValueError(
            f"checkpoint replay holds {n} transitions, the buffer has room for {rb.buffer_size}"
        )
    for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        getattr(rb, k)[:n] = tensors[f"replay/{k}"].numpy()
    rb.full = bool(meta["full"]) and n == rb.buffer_size
    rb.pos = meta["pos"] if rb.full else n


def _learner_state(learner: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    tensors: dict[str, Any] = {}
    meta: dict[str, Any] = {"n_episodes": learner.n_episodes, "n_successes": learner.n_successes}
    clf = learner.classifier
    if clf is not None:
        meta["clf"] = {
            "n_pos": len(clf.positives),
            "n_neg": len(clf.negatives),
            "n_fits": clf.n_fits,
        }
        for name, dq in (("pos", clf.positives), ("neg", clf.negatives)):
            for i, x in enumerate(dq):
                tensors[f"clf/{name}/{i}"] = _t(x)
        if clf.model is not None:
            tensors["clf/net"] = clf.model.net.state_dict()
    ivf = learner.ivf
    if ivf is not None:
        st = ivf.state_dict(include_replay=True)
        tensors["ivf/online"], tensors["ivf/target"] = st["online"], st["target"]
        tensors["ivf/optimizer"] = st["optimizer"]
        r = st["replay"]
        for k in ("goal", "action", "cumulant", "done", "next_action", "has_next_action"):
            tensors[f"ivf/replay/{k}"] = _t(r[k])
        for k in ("obs", "next_obs"):
            tensors[f"ivf/replay/{k}"] = _t(r[k]["_"])
        meta["ivf"] = {"n_updates": st["n_updates"], "rng": st["rng"], "pos": r["pos"]}
    return tensors, meta


def _load_learner(learner: Any, tensors: dict[str, Any], meta: dict[str, Any]) -> None:
    learner.n_episodes, learner.n_successes = meta["n_episodes"], meta["n_successes"]
    clf = learner.classifier
    if clf is not None:
        m = meta["clf"]
        clf.positives.clear()
        clf.negatives.clear()
        clf.positives.extend(tensors[f"clf/pos/{i}"].numpy() for i in range(m["n_pos"]))
        clf.negatives.extend(tensors[f"clf/neg/{i}"].numpy() for i in range(m["n_neg"]))
        clf.n_fits = m["n_fits"]
        clf.mean = clf.std = None  # standardize: recomputed from the examples of the last fit
        if "clf/net" in tensors:
            from sb3_initsets.learners.classifiers import InitiationClassifier

            model = InitiationClassifier(
                clf.observation_space, clf.goal_space, **clf.fit_kwargs, max_examples=1
            )
            model.net.load_state_dict(tensors["clf/net"])
            model.trained = True
            clf.model = model
    ivf = learner.ivf
    if ivf is not None:
        m = meta["ivf"]
        ivf.online.load_state_dict(tensors["ivf/online"])
        ivf.target.load_state_dict(tensors["ivf/target"])
        ivf.optimizer.load_state_dict(tensors["ivf/optimizer"])
        ivf.n_updates, ivf.rng.bit_generator.state = m["n_updates"], m["rng"]
        n = len(tensors["ivf/replay/cumulant"])
        ivf._obs["_"][:n] = tensors["ivf/replay/obs"].numpy()
        ivf._next_obs["_"][:n] = tensors["ivf/replay/next_obs"].numpy()
        for k in ("goal", "action", "cumulant", "done", "next_action", "has_next_action"):
            getattr(ivf, f"_{k}")[:n] = tensors[f"ivf/replay/{k}"].numpy()
        ivf.size, ivf.pos = n, m["pos"]


def save(run: Any, model: Any, env: Any) -> int:
    """Write a checkpoint into ``run`` (a RunDir); ``env`` is the run's ``SelectedStarts``."""
    pol = model.policy
    tensors: dict[str, Any] = {
        "policy": pol.state_dict(),
        "actor_optimizer": pol.actor.optimizer.state_dict(),
        "critic_optimizer": pol.critic.optimizer.state_dict(),
        "last_obs": _t(model._last_obs),
        "last_original_obs": _t(model._last_original_obs)
        if model._last_original_obs is not None
        else th.zeros(0),
        "torch_rng": th.get_rng_state(),
    }
    rt, rmeta = _replay(model)
    tensors.update(rt)
    sel = env.selector
    lt, lmeta = _learner_state(sel.scorer)
    tensors.update(lt)
    tensors["selector/counts"] = _t(sel.counts)
    meta = {
        "format": FORMAT,
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "episode_num": int(model._episode_num),
        "replay": rmeta,
        "np_global": _np_global_state(),
        "action_space_rng": model.action_space.np_random.bit_generator.state,
        "selector_rng": sel.rng.bit_generator.state,
        "learner": lmeta,
        "wrapper": {"n_episodes": env.n_episodes, "next_start": env._start},
    }
    return run.write_checkpoint(env.n_episodes, {"tensors": tensors, "state": meta})


def load(run: Any, model: Any, env: Any) -> None:
    """Restore ``run``'s checkpoint (a RunDir) into a freshly built ``model`` and ``env``."""
    from stable_baselines3.common.logger import configure

    parts = run.read_checkpoint()
    tensors, meta = parts["tensors"], parts["state"]
    if meta.get("format") != FORMAT:
        raise ValueError(f"{run.path} holds no manipulation checkpoint ({meta.get('format')!r})")
    pol = model.policy
    pol.load_state_dict(tensors["policy"])
    pol.actor.optimizer.load_state_dict(tensors["actor_optimizer"])
    pol.critic.optimizer.load_state_dict(tensors["critic_optimizer"])
    _load_replay(model, tensors, meta["replay"])
    model.num_timesteps = meta["num_timesteps"]
    model._n_updates = meta["n_updates"]
    model._episode_num = meta["episode_num"]
    sel = env.selector
    sel.counts = tensors["selector/counts"].numpy().copy()
    sel.rng.bit_generator.state = meta["selector_rng"]
    _load_learner(sel.scorer, tensors, meta["learner"])
    env.n_episodes = meta["wrapper"]["n_episodes"]
    # the start of the next episode was already chosen (and counted) before the checkpoint
    env.pending_start = meta["wrapper"]["next_start"]
    model.set_logger(configure(None, [""]))
    model._last_obs = model.env.reset()
    model._last_episode_starts = np.ones((1,), bool)
    if not np.array_equal(model._last_obs, tensors["last_obs"].numpy()):
        raise RuntimeError("resumed start observation differs from the checkpoint's")
    model._last_original_obs = None
    # RNGs last: the reset above must not consume them
    _set_np_global_state(meta["np_global"])
    th.set_rng_state(tensors["torch_rng"])
    model.action_space.np_random.bit_generator.state = meta["action_space_rng"]
    # the checkpoint was taken before the gradient update of its step: run it now
    if model.num_timesteps > model.learning_starts and model.gradient_steps > 0:
        model.train(gradient_steps=model.gradient_steps, batch_size=model.batch_size)
