"""Short-goal reaching on the point maze: GoalTD3 (final / future relabel) vs SB3 TD3 + HER.

Each episode: a training start (the domain's random open-cell start), a goal uniform within
+-D of it inside the same cell (straight line, no wall between), T steps, rollout ends at the
first reach (GoalTD3, as an option does) or at T (SB3 HER, standard). Same network, batch, lr,
Gaussian noise 0.1, 1000 random steps first, 1 update per step. Greedy evaluation on 100 fixed
(start, goal) pairs every EVAL updates (success within 50 steps; mean cosine between the first
greedy action, in the paper frame, and the goal direction). GoalTD3 variants also report the
share of saturated actor outputs and, at the end, reaching the task goal (20, 20) from 20
random training starts in 400 steps (greedy, epsilon 0.2, epsilon 0.8).

usage: [MODE=short|dsc] [EPS=e] [SAVE=replay.npz] python scripts/dsc_diag/her_compare.py VARIANT UPDATES [seed]
VARIANT: final | future | future_scaled | final_scaled (GoalTD3) | sb3 (SB3 TD3 + HerReplayBuffer)
MODE=dsc: the DSC goal option's problem instead (100-step episodes from random training starts
to a goal around (20, 20)); EPS: GoalTD3's epsilon-greedy (default 0: Gaussian noise only, as SB3).
Diagnosis of issue 12, see docs/results-dsc.md.
"""

import os
import sys
import time

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from gym_options.domains.medium_maze import OPEN_CELLS, cell_centre
from gym_options.domains.point_maze import PointMediumMazeEnv
from sb3_initsets.skill_chaining.uvfa import GoalTD3

th.set_num_threads(1)
variant, UPDATES = sys.argv[1], int(sys.argv[2])
seed = int(sys.argv[3]) if len(sys.argv) > 3 else 0
T, D, EVAL, WARM = 50, 2.5, 2000, 1000
EPS = float(os.environ.get("EPS", "0"))
NET, BATCH = (64, 64), 128
TOL = 0.5


MODE = os.environ.get("MODE", "short")
if MODE == "dsc":
    T = 100


def sample_pair(rng, mode=None):
    if (mode or MODE) == "dsc":  # the DSC goal option's problem: random start, task goal
        s = env._sample_start(rng)
        g = np.array([20.0, 20.0]) + rng.uniform(-1.0, 1.0, 2)
        return s, g.astype(np.float32)
    c = cell_centre(OPEN_CELLS[int(rng.integers(len(OPEN_CELLS)))])
    lim = 2.0 - 0.45
    s = c + rng.uniform(-1.0, 1.0, 2)
    while True:
        g = s + rng.uniform(-D, D, 2)
        if np.all(np.abs(g - c) < lim) and np.linalg.norm(g - s) > TOL:
            return s, g.astype(np.float32)


env = PointMediumMazeEnv()
env.reset(seed=seed)
erng = np.random.default_rng(1234)
EVAL_PAIRS = [sample_pair(erng, "short") for _ in range(100)]


def evaluate(policy):
    succ, cos = 0, []
    for s, g in EVAL_PAIRS:
        obs, _ = env.reset(options={"xy": s})
        # (short-goal pairs: 50 steps)
        a0 = policy(obs, g)
        d = g - obs[:2]
        a_paper = np.array([a0[0], -a0[1]])  # action is MuJoCo's force: y flipped
        cos.append(a_paper @ d / (np.linalg.norm(a_paper) * np.linalg.norm(d) + 1e-8))
        for _ in range(50):
            obs, *_ = env.step(policy(obs, g))
            if np.linalg.norm(obs[:2] - g) < TOL:
                succ += 1
                break
    return succ, float(np.mean(cos))


reached = lambda a, g: np.linalg.norm(np.asarray(a) - np.asarray(g), axis=-1) < TOL  # noqa


def run_goaltd3():
    obs_space = env.observation_space
    goal_space = spaces.Box(-6, 26, (2,), np.float32)
    ag = GoalTD3(
        obs_space,
        goal_space,
        env.action_space,
        reached,
        net_arch=NET,
        batch_size=BATCH,
        scale_inputs="scaled" in variant,
        seed=seed,
        **({"her_future_goals": 4} if variant.startswith("future") else {}),
    )
    rng = np.random.default_rng(seed)
    steps = 0
    next_eval = 0
    log = []
    hits = 0
    episodes = 0
    while ag.n_updates < UPDATES:
        if ag.n_updates >= next_eval:
            s, c = evaluate(lambda o, g: ag.greedy(o, g)[0])
            log.append((ag.n_updates, s, c))
            print(
                variant,
                ag.n_updates,
                "greedy succ/100",
                s,
                "cos",
                round(c, 3),
                "train hits",
                hits,
                "/",
                episodes,
                flush=True,
            )
            next_eval += EVAL
        s, g = sample_pair(rng)
        obs, _ = env.reset(options={"xy": s})
        S, A, AG = [obs], [], [obs[:2].copy()]
        for _ in range(T):
            a = ag.random_action() if steps < WARM else ag.act(obs, g, epsilon=EPS)
            obs, *_ = env.step(a)
            S.append(obs), A.append(a), AG.append(obs[:2].copy())
            steps += 1
            if steps > WARM:
                ag.train(1.0)
            if reached(obs[:2], g):
                hits += 1
                break
        episodes += 1
        ag.add_rollout(np.array(S), np.array(AG), np.array(A), g)
    s, c = evaluate(lambda o, g: ag.greedy(o, g)[0])
    log.append((ag.n_updates, s, c))
    buf = ag.model.replay_buffer
    x = buf.observations[: buf.size(), 0]
    sat = (np.abs(ag.model.actor(th.as_tensor(x[:2000])).detach().numpy()) > 0.99).mean()
    print(
        variant,
        ag.n_updates,
        "greedy succ/100",
        s,
        "cos",
        round(c, 3),
        "sat",
        round(sat, 2),
        "frac r=0",
        (buf.rewards[: buf.size()] == 0).mean().round(3),
        flush=True,
    )
    far_rng = np.random.default_rng(7)
    for eps in (-1.0, 0.2, 0.8):
        ok = []
        for _ in range(20):
            obs, _ = env.reset(options={"xy": env._sample_start(far_rng)})
            G = np.array([20.0, 20.0], np.float32)
            hit = None
            for t in range(400):
                a = ag.greedy(obs, G)[0] if eps < 0 else ag.act(obs, G, epsilon=eps)
                obs, *_ = env.step(a)
                if np.linalg.norm(obs[:2] - G) < TOL:
                    hit = t + 1
                    break
            ok.append(hit)
        print(
            "far goal (20,20), 400 steps, eps",
            eps,
            sum(h is not None for h in ok),
            "/20",
            flush=True,
        )
    if os.environ.get("SAVE"):
        n = buf.size()
        np.savez(
            os.environ["SAVE"],
            x=buf.observations[:n, 0],
            nx=buf.next_observations[:n, 0],
            a=buf.actions[:n, 0],
            r=buf.rewards[:n, 0],
            d=buf.dones[:n, 0],
        )
    return log


class GoalView(gym.Env):
    def __init__(self):
        self.observation_space = spaces.Dict(
            {
                "observation": env.observation_space,
                "achieved_goal": spaces.Box(-6, 26, (2,), np.float32),
                "desired_goal": spaces.Box(-6, 26, (2,), np.float32),
            }
        )
        self.action_space = env.action_space
        self.rng = np.random.default_rng(seed)

    def _o(self, obs):
        return {"observation": obs, "achieved_goal": obs[:2].copy(), "desired_goal": self.g}

    def reset(self, *, seed=None, options=None):
        s, self.g = sample_pair(self.rng)
        obs, _ = env.reset(options={"xy": s})
        self.t = 0
        return self._o(obs), {}

    def step(self, a):
        obs, *_ = env.step(a)
        self.t += 1
        r = float(self.compute_reward(obs[:2], self.g, {}))
        return self._o(obs), r, False, self.t >= T, {"is_success": r == 0.0}

    def compute_reward(self, achieved, desired, info):
        return -(np.linalg.norm(achieved - desired, axis=-1) >= TOL).astype(np.float32)


def run_sb3():
    from stable_baselines3 import TD3, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    model = TD3(
        "MultiInputPolicy",
        GoalView(),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=WARM,
        batch_size=BATCH,
        policy_kwargs={"net_arch": list(NET)},
        action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)),
        seed=seed,
        device="cpu",
        train_freq=1,
        gradient_steps=1,
    )

    def pol(o, g):
        a, _ = model.predict(
            {"observation": o, "achieved_goal": o[:2], "desired_goal": g}, deterministic=True
        )
        return a

    class CB(BaseCallback):
        def _on_step(self):
            return True

    done = 0
    while done <= UPDATES:
        s, c = evaluate(pol)
        print("sb3", done, "greedy succ/100", s, "cos", round(c, 3), flush=True)
        model.learn(EVAL + (WARM if done == 0 else 0), reset_num_timesteps=False, callback=CB())
        done += EVAL
    far_rng = np.random.default_rng(7)
    ok = 0
    for _ in range(20):
        obs, _ = env.reset(options={"xy": env._sample_start(far_rng)})
        G = np.array([20.0, 20.0], np.float32)
        for _ in range(400):
            obs, *_ = env.step(pol(obs, G))
            if np.linalg.norm(obs[:2] - G) < TOL:
                ok += 1
                break
    print("sb3 far goal (20,20), 400 steps, greedy", ok, "/20", flush=True)


t0 = time.time()
run_sb3() if variant == "sb3" else run_goaltd3()
print("wall", round(time.time() - t0), "s")
