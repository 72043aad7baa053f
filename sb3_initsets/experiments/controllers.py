"""Ground truth on FourRooms: which start states each option can succeed from.

Runs every (start state, option) pair through the option-execution view with a shortest-path
(BFS) controller and a uniformly random controller, all pairs in lockstep, and reports per option
the fraction of S0 from which each controller succeeds within the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import gym_options  # noqa: F401  (registers the envs)
from gym_options.domains.four_rooms import DIR_VEC, FourRoomsEnv

__all__ = ["ControllerResult", "four_rooms_controller_success"]


@dataclass
class ControllerResult:
    """Success matrix ``success[s0, o]`` per controller, and the option names."""

    options: list[str]
    success: dict[str, np.ndarray]

    def table(self) -> str:
        names = list(self.success)
        head = f"{'option':14s}" + "".join(f"{n:>12s}" for n in names)
        lines = [head, "-" * len(head)]
        for o, opt in enumerate(self.options):
            lines.append(
                f"{opt:14s}" + "".join(f"{self.success[n][:, o].mean():12.3f}" for n in names)
            )
        lines.append(f"{'all':14s}" + "".join(f"{self.success[n].mean():12.3f}" for n in names))
        return "\n".join(lines)


def _lockstep(d: FourRoomsEnv, policy: str, rng: np.random.Generator) -> np.ndarray:
    """Roll out every (s0, o) pair at once on the grid's own dynamics (turns and forward)."""
    n0, n_opt = len(d.start_states), len(d.options)
    cells = np.array([s.state.agent_pos for s in d.start_states])
    goals = [tuple(o.info["cell"]) for o in d.options]
    dist = np.stack([d.distances_to(c) for c in goals])  # [O, X, Y, D]
    pos = np.repeat(cells, n_opt, axis=0)  # pair k = s0 * O + o, Algorithm 1's order
    xyd = np.concatenate([pos, np.zeros((len(pos), 1), np.int64)], axis=1)
    opt = np.tile(np.arange(n_opt), n0)
    goal_xy = np.array(goals)[opt]
    done = np.zeros(len(xyd), bool)
    success = np.zeros(len(xyd), bool)
    for _ in range(d.options[0].horizon):
        live = ~done
        if policy == "bfs":
            a = np.empty(len(xyd), np.int64)
            for o in range(n_opt):
                m = opt == o
                a[m] = d.greedy_actions(dist[o], xyd[m])
        else:
            a = rng.integers(0, 3, size=len(xyd))
        x, y, dd = xyd[:, 0], xyd[:, 1], xyd[:, 2]
        fx, fy = x + DIR_VEC[dd, 0], y + DIR_VEC[dd, 1]
        fwd = (a == 2) & d.free[fx, fy] & live
        xyd[fwd, 0], xyd[fwd, 1] = fx[fwd], fy[fwd]
        xyd[:, 2] = np.where(
            live & (a == 0), (dd - 1) % 4, np.where(live & (a == 1), (dd + 1) % 4, dd)
        )
        hit = live & np.all(xyd[:, :2] == goal_xy, axis=1)
        success |= hit
        done |= hit
    return success.reshape(n0, n_opt)


def four_rooms_controller_success(
    *, seed: int = 0, check_with_env: bool = True
) -> ControllerResult:
    """Success of BFS and random controllers from every start state for every option.

    The batched grid rollout is cross-checked against the real option-execution view for a
    sample of pairs when ``check_with_env`` (so the fast path cannot drift from the env).
    """
    env = gym.make("InitSet-FourRooms-Symbolic-v0")
    d: FourRoomsEnv = env.unwrapped
    rng = np.random.default_rng(seed)
    result = ControllerResult(
        options=d.option_names,
        success={"bfs": _lockstep(d, "bfs", rng), "random": _lockstep(d, "random", rng)},
    )
    if check_with_env:
        dist = [d.distances_to(tuple(o.info["cell"])) for o in d.options]
        for k in np.random.default_rng(seed).choice(
            len(d.start_states) * len(d.options), 40, replace=False
        ):
            s0, o = divmod(int(k), len(d.options))
            env.reset(options={"option": o, "start_state": s0})
            for _ in range(d.options[o].horizon):
                a = d.greedy_actions(dist[o], np.array([[*d.agent_cell, d.agent_dir]]))[0]
                _, _, term, trunc, info = env.step(int(a))
                if term or trunc:
                    break
            if info["is_success"] != result.success["bfs"][s0, o]:
                raise RuntimeError(
                    f"batched BFS rollout disagrees with the env at s0={s0}, option={o}"
                )
    return result
