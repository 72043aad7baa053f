"""Per-env windows that turn a stream of 1-step transitions into n-step ones.

The IVF's cumulant is 1 only on the step that reaches the goal, and with gamma 1 (the
callback's default) an n-step target needs no per-step discount: ``c_t + ... + c_{t+k-1} +
(1 - done) V(s_{t+k})`` with ``k = min(n, steps to the episode's end)``. So an n-step row is an
ordinary ``(s_t, g, a_t, s_{t+k}, sum c, done)`` row and the IVF trains on it unchanged; with n
at least the horizon it is the Monte Carlo target. Rows are emitted as soon as their window is
full or their episode ends, in the order the windows close.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class NStepWindows:
    """The open n-step windows of ``n_envs`` parallel envs.

    :param n: steps per window (``n >= 1``; 1 passes rows straight through).
    :param n_envs: number of parallel envs (rows per ``push``).
    """

    def __init__(self, n: int, n_envs: int) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_step must be a positive int, got {n!r}")
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive int, got {n_envs!r}")
        self.n, self.n_envs = int(n), int(n_envs)
        # per env: [obs row (dict), goal, action, cumulant sum] of each open window, oldest first
        self.open: list[list[list[Any]]] = [[] for _ in range(self.n_envs)]

    def push(
        self,
        obs: dict[str, np.ndarray],
        goal: np.ndarray,
        action: np.ndarray,
        next_obs: dict[str, np.ndarray],
        cumulant: np.ndarray,
        done: np.ndarray,
        episode_end: np.ndarray,
    ) -> (
        tuple[
            dict[str, np.ndarray],
            np.ndarray,
            np.ndarray,
            dict[str, np.ndarray],
            np.ndarray,
            np.ndarray,
        ]
        | None
    ):
        """Add one step of every env; return the n-step rows that closed (or None).

        ``done`` is the target's done flag (1 = no bootstrap), ``episode_end`` where the env's
        episode ended (termination or cut-off): every open window of that env closes with the
        step's ``next_obs`` and ``done``. Elsewhere only a window that reached n steps closes
        (``done`` 0: it bootstraps from ``next_obs``)."""
        closed: list[tuple[list[Any], int, float]] = []
        for i in range(self.n_envs):
            wins = self.open[i]
            wins.append([{k: np.array(v[i]) for k, v in obs.items()}, goal[i], action[i], 0.0])
            c = float(cumulant[i])
            if c:
                for w in wins:
                    w[3] += c
            if episode_end[i]:
                closed.extend((w, i, float(done[i])) for w in wins)
                wins.clear()
            elif len(wins) == self.n:
                closed.append((wins.pop(0), i, 0.0))
        if not closed:
            return None
        keys = list(obs)
        o = {k: np.stack([w[0][k] for w, _, _ in closed]) for k in keys}
        g = np.stack([w[1] for w, _, _ in closed])
        a = np.stack([w[2] for w, _, _ in closed])
        envs = np.array([i for _, i, _ in closed])
        no = {k: np.asarray(next_obs[k])[envs] for k in keys}
        c = np.array([w[3] for w, _, _ in closed], np.float32)
        d = np.array([dn for _, _, dn in closed], np.float32)
        return o, g, a, no, c, d
