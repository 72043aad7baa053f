"""The time input removes the cut-off bias of a horizon-limited IVF (IVFCallback's default).

A walk on a line: the greedy option policy steps right towards the goal cell, the behaviour
policy stalls with probability 0.3. Within H = 4 steps the greedy policy reaches the goal from
s0 >= 3 and never from further away. Trained on the same transitions with cut-offs as failures,
the IVF without the time input reads a stalled rollout's last steps as failures of their states
and underestimates the reachable starts; with ``time_left`` it matches the truth.
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import spaces

from sb3_initsets.callbacks import CALLBACK_IVF_DEFAULTS
from sb3_initsets.learners.ivf import IVF, TIME_LEFT_KEY

L, GOAL, H = 8, 7, 4


def _one_hot(pos: np.ndarray) -> np.ndarray:
    return np.eye(L, dtype=np.float32)[pos]


def _transitions(rng: np.random.Generator, episodes: int) -> dict[str, np.ndarray]:
    rows: dict[str, list] = {k: [] for k in ("pos", "next", "left", "c", "done", "a")}
    for _ in range(episodes):
        pos = int(rng.integers(0, GOAL))
        for t in range(H):
            a = int(rng.random() < 0.3)  # 0: step right (the greedy action), 1: stall
            nxt = min(pos + (a == 0), GOAL)
            success = nxt == GOAL
            for k, v in zip(rows, (pos, nxt, (H - t) / H, success, success or t == H - 1, a)):
                rows[k].append(v)
            pos = nxt
            if success:
                break
    return {k: np.asarray(v) for k, v in rows.items()}


def test_time_left_removes_the_cut_off_bias() -> None:
    torch.manual_seed(0)
    d = _transitions(np.random.default_rng(0), 1500)
    goal_space = spaces.Box(0.0, 1.0, (1,), np.float32)
    pos_space = spaces.Box(0.0, 1.0, (L,), np.float32)
    kw = {**CALLBACK_IVF_DEFAULTS, "net_arch": (64,), "seed": 0}
    right = lambda obs, g: np.zeros(len(g), np.int64)  # noqa: E731 - the greedy policy
    truth = (GOAL - np.arange(GOAL) <= H).astype(np.float32)
    s0 = {"pos": _one_hot(np.arange(GOAL))}
    goal = np.ones((len(d["pos"]), 1), np.float32)
    errors = {}
    for aware in (False, True):
        space = {"pos": pos_space}
        obs, nxt = {"pos": _one_hot(d["pos"])}, {"pos": _one_hot(d["next"])}
        if aware:
            space[TIME_LEFT_KEY] = spaces.Box(0.0, 1.0, (1,), np.float32)
            obs[TIME_LEFT_KEY] = d["left"][:, None].astype(np.float32)
            nxt[TIME_LEFT_KEY] = (d["left"] - 1 / H)[:, None].astype(np.float32)
        ivf = IVF(spaces.Dict(space), goal_space, spaces.Discrete(2), policy=right, **kw)
        ivf.add(obs, goal, d["a"], nxt, d["c"].astype(np.float32), d["done"])
        for _ in range(20):  # 2,000 updates: 0.07 with the time input at 1,500, 0.33 without
            ivf.update(100)
        v = ivf.value(s0, np.ones((GOAL, 1), np.float32))  # the full horizon when aware
        errors[aware] = float(np.abs(v - truth).mean())
    assert errors[True] < 0.1, errors
    assert errors[False] > errors[True] + 0.1, errors
