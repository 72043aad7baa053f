"""NStepWindows against a plain per-episode computation, and IVFCallback's n_step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN

import gym_options  # noqa: F401
from sb3_initsets.callbacks import IVFCallback
from sb3_initsets.common.nstep import NStepWindows


def _episodes(rng, n_envs, steps):
    """Per env a stream of (state id, cumulant, done, episode end): ids count up, episodes end
    at random; an ending step is a success (c = 1, done) or a cut-off (c = 0, not done)."""
    streams = []
    for e in range(n_envs):
        rows = []
        for k in range(steps):
            end = rng.random() < 0.2
            success = end and rng.random() < 0.5
            rows.append((1000 * e + k, float(success), float(success), end))
        streams.append(rows)
    return streams


def _expected(stream, n):
    """(start id, next id, sum c, done) of every n-step row of one env's stream."""
    out, start = [], 0
    for k, (_, _, _, end) in enumerate(stream):
        if not end and k != len(stream) - 1:
            continue
        ep = stream[start : k + 1]  # one episode; the last one may be unfinished
        T = len(ep)
        for t in range(T):
            j = min(t + n, T)
            if j == T and not ep[-1][3] and j - t < n:
                continue  # still open at the end of the stream
            next_id = ep[j - 1][0] + 1  # s' of the window's last step
            c = sum(r[1] for r in ep[t:j])
            done = ep[-1][2] if j == T else 0.0
            out.append((ep[t][0], next_id, c, done))
        start = k + 1
    return out


@pytest.mark.parametrize("n", [1, 3, 7])
@pytest.mark.parametrize("n_envs", [1, 4])
def test_windows_equal_a_per_episode_computation(n: int, n_envs: int) -> None:
    rng = np.random.default_rng(n * 10 + n_envs)
    streams = _episodes(rng, n_envs, 60)
    w = NStepWindows(n, n_envs)
    got = []
    for k in range(60):
        ids = np.array([s[k][0] for s in streams], np.float32)
        rows = w.push(
            {"x": ids[:, None]},
            np.tile([0.5, 0.5], (n_envs, 1)).astype(np.float32),
            ids.astype(np.int64),
            {"x": (ids + 1)[:, None]},
            np.array([s[k][1] for s in streams], np.float32),
            np.array([s[k][2] for s in streams], np.float32),
            np.array([s[k][3] for s in streams]),
        )
        if rows is not None:
            o, g, a, no, c, d = rows
            assert np.array_equal(o["x"][:, 0], a) and g.shape == (len(a), 2)
            got += list(zip(a.tolist(), no["x"][:, 0].tolist(), c.tolist(), d.tolist()))
    want = [r for s in streams for r in _expected(s, n)]
    assert sorted(got) == sorted(want) and len(got) == len(set(got))


def test_windows_refuse_bad_sizes() -> None:
    with pytest.raises(ValueError, match="n_step must be a positive int, got 0"):
        NStepWindows(0, 1)
    with pytest.raises(ValueError, match="n_envs must be a positive int, got 0"):
        NStepWindows(2, 0)


def _rows(ivf, k=None):
    k = ivf.size if k is None else k
    cat = lambda d: np.concatenate([d[key][:k] for key in sorted(d)], 1)  # noqa: E731
    return cat(ivf._obs), cat(ivf._next_obs), ivf._cumulant[:k], ivf._done[:k]


@pytest.mark.parametrize("n", [2, 5])  # 2: the shortest window that is not TD(0)
def test_ivf_callback_stores_the_n_step_rows_of_its_1_step_stream(n: int) -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=6, sampler="uniform")
    model = DQN("MultiInputPolicy", env, learning_starts=1000, seed=0)
    one, multi = IVFCallback(), IVFCallback(n_step=n)
    model.learn(1500, callback=[one, multi])
    s, ns, c, d = _rows(one.ivf)  # one env: the replay is the stream, in order
    want, start = [], 0
    for k in np.flatnonzero(d == 1):  # horizon cut-offs are done too (horizon_is_failure)
        for t in range(start, k + 1):
            j = min(t + n, k + 1)
            done = d[k] if j == k + 1 else 0.0
            want.append((*s[t], *ns[j - 1], c[t:j].sum(), done))
        start = k + 1
    for t in range(start, len(d) - n + 1):  # the unfinished last episode: full windows only
        want.append((*s[t], *ns[t + n - 1], c[t : t + n].sum(), 0.0))
    sn, nsn, cn, dn = _rows(multi.ivf)
    got = [(*a, *b, x, y) for a, b, x, y in zip(sn, nsn, cn, dn)]
    assert sorted(got) == sorted(want)  # windows still open at the end are not stored
    assert multi.ivf.size == len(want) > 1000 and c.sum() > 0  # some successes to sum
    span = np.rint((sn[:, -1] - nsn[:, -1]) * 6)  # time_left is the last key: steps s -> s'
    assert set(span.tolist()) == set(range(1, n + 1))


def test_ivf_callback_n_step_needs_gamma_1() -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=6)
    model = DQN("MultiInputPolicy", env, learning_starts=1000, seed=0)
    for n in (2, 3):
        with pytest.raises(ValueError, match=rf"n_step={n}\) needs the IVF's gamma 1"):
            model.learn(10, callback=IVFCallback(n_step=n, ivf_kwargs={"gamma": 0.99}))
    with pytest.raises(ValueError, match="n_step must be a positive int, got 0"):
        IVFCallback(n_step=0)
