"""IVFCallback learns: its IVF's values match the exact success probabilities of the policy.

The slippery chain (``toy_envs``) gives ``V^pi(s, g)`` exactly for any fixed policy, so the value
the callback's IVF learns from an SB3 model's transitions can be checked against the truth, per
start cell and option, instead of only checking that training ran.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3 import DQN

from sb3_initsets.callbacks import IVFCallback
from sb3_initsets.learners.ivf import IVF
from sb3_initsets.learners.toy_envs import make_chain

N, GAMMA = 7, 0.99


def _states(onehot: np.ndarray) -> dict[str, np.ndarray]:
    cell = onehot.argmax(1)
    return {"observation": onehot, "achieved_goal": (cell / (N - 1)).astype(np.float32)[:, None]}


def _value_errors(ivf: IVF, cb: IVFCallback, dom) -> tuple[np.ndarray, np.ndarray]:
    """|IVF value - exact V^pi| and |mean of V^pi - V^pi| over every (start cell, option)."""

    def policy(onehot, goals):  # the model's greedy policy, the one the callback bootstraps with
        return cb.greedy_policy(_states(onehot), np.asarray(goals, np.float32)).cpu().numpy()

    truth = dom.success_probabilities(policy=policy, gamma=GAMMA)
    eye = np.eye(N, dtype=np.float32)
    err, const = [], []
    for k, option in enumerate(dom.options):
        starts = [s for s in range(1, N) if s != option.info["cell"]]
        goals = np.repeat(option.goal[None], len(starts), 0).astype(np.float32)
        v = ivf.value(_states(eye[starts]), goals, policy=cb.greedy_policy)
        err.append(np.abs(v - truth[k, starts]))
        const.append(np.abs(truth[k, starts].mean() - truth[k, starts]))
    return np.concatenate(err), np.concatenate(const)


def test_ivf_callback_learns_the_success_probabilities_of_the_greedy_policy():
    # DQN never trains (learning_starts beyond the run): it acts uniformly at random and its
    # greedy policy, which the callback's IVF evaluates (bootstrap="policy"), stays fixed, so
    # the exact V^pi is a fixed target.
    # Calibration, scripts/calibrate_ivf_callback.py (these settings, seeds 0, 1, 2): mean |error|
    # of the learned IVF 0.034, 0.050, 0.103 (max 0.24, 0.10, 0.25); a constant that knows the
    # true mean 0.24, 0.13, 0.13; the untrained IVF 0.44, 0.27, 0.25 (max 0.52, 0.45, 0.45).
    # The bounds (mean < 0.12, max < 0.3) pass every seed; at the seed used here (0) the two
    # non-learners score more than 0.2 and 0.4 (asserted), i.e. twice the bound or more.
    # ~17 s CPU including imports (one core).
    env = make_chain(n_states=N, slip=0.2, horizon=30)
    model = DQN(
        "MultiInputPolicy",
        env,
        policy_kwargs={"net_arch": [32]},
        learning_starts=10**9,
        buffer_size=5000,
        seed=0,
    )
    ivf_kwargs = {"net_arch": (64,), "gamma": GAMMA, "learning_rate": 3e-3, "tau": 0.05}
    cb = IVFCallback(
        ivf_kwargs={**ivf_kwargs, "batch_size": 64, "seed": 0}, train_freq=1, gradient_steps=2
    )
    model.learn(2000, callback=cb)
    dom = env.unwrapped
    err, const = _value_errors(cb.ivf, cb, dom)
    untrained = IVF(cb.ivf.observation_space, cb.ivf.goal_space, cb.ivf.action_space, seed=0)
    untrained_err, _ = _value_errors(untrained, cb, dom)
    # the target is not trivial: a constant guess is far off, and so is the untrained IVF
    assert const.mean() > 0.2 and untrained_err.mean() > 0.4, (const.mean(), untrained_err.mean())
    assert err.mean() < 0.12 and err.max() < 0.3, (err.mean(), err.max())
