"""The accuracy experiment on every registered domain with start states and discrete actions.

Each runs 2 sweeps at tiny budgets (short horizon, a few start states, a few updates) with the
protocol's own option policy, so observation layouts (HWC images, CHW frame stacks, vectors,
the goal as an image channel) all pass through acting, replay insertion and gradient steps.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

SMALL_POLICY = {
    "buffer_size": 2_000,
    "learning_starts": 40,
    "update_every": 16,
    "batch_size": 8,
    "net_arch": [16],
}

CASES = {
    "symbolic": dict(env_id="InitSet-FourRooms-Symbolic-v0", start_state_stride=26, n_envs=8),
    "fourrooms-image": dict(env_id="InitSet-FourRooms-v0", start_state_stride=52, n_envs=8),
    "fourrooms-paper": dict(
        env_id="InitSet-FourRooms-v0",
        start_state_stride=52,
        n_envs=8,
        goal_as_image=True,
        env_kwargs={"full_action_space": True, "horizon": 8},
    ),
    "montezuma": dict(env_id="InitSet-MontezumaRevenge-v0", start_state_stride=10, n_envs=4),
}


@pytest.mark.parametrize("case", list(CASES))
def test_two_sweeps_on_each_discrete_domain(case: str, tmp_path) -> None:
    kw = {"env_kwargs": {"horizon": 8}, **CASES[case]}
    cfg = AccuracyConfig(
        method="weighted",
        episodes=2,
        seed=0,
        gestation=1,
        ivf_updates_min=8,
        ivf_updates_max=8,
        ivf_learning_starts=16,
        policy_kwargs=SMALL_POLICY,
        learner_kwargs={"ivf_kwargs": {"buffer_size": 2_000, "net_arch": [16]}},
        checkpoint_every=0,
        **kw,
    )
    res = run_accuracy(cfg, tmp_path, progress=False)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["episodes_done"] == 2 and (tmp_path / "metrics.csv").stat().st_size > 0
    assert res.valid.sum() == m["scored_pairs"] > 0
    # everything is initiated in sweep 0 (gestation), so the policy's replay got every
    # scored rollout's transitions and trained on them
    train = m["train"]
    assert train[0]["policy_transitions"] >= res.valid.sum()  # at least one step per rollout
    assert train[1]["policy_transitions"] > train[0]["policy_transitions"]
    assert sum(t["policy_updates"] for t in train) > 0
    assert np.isfinite([t["policy_loss"] for t in train if "policy_loss" in t]).all()
