"""SB3's tensorboard_log with the initiation callbacks writes initiation/* scalars."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
from stable_baselines3 import DQN
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.callbacks import InitiationClassifierCallback, IVFCallback


def test_tensorboard_log_has_initiation_scalars(tmp_path: Path) -> None:
    env = gym.make("InitSet-FourRooms-Symbolic-v0", horizon=10)  # short rollouts: many dumps
    model = DQN(
        "MultiInputPolicy",
        env,
        learning_starts=50,
        policy_kwargs={"net_arch": [32]},
        tensorboard_log=str(tmp_path),
        seed=0,
    )
    ivf = IVFCallback(ivf_kwargs={"net_arch": (32,)})
    clf = InitiationClassifierCallback(weighted=True, ivf=ivf, refit_every=4)
    model.learn(400, callback=[ivf, clf], tb_log_name="run", log_interval=2)
    (run_dir,) = tmp_path.glob("run_*")
    events = EventAccumulator(str(run_dir))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    expected = {
        "initiation/ivf_loss",
        "initiation/ivf_value",
        "initiation/ivf_updates",
        "initiation/rollout_success_rate",
        "initiation/n_negative",  # logged at every classifier refit
    }
    assert expected <= tags, sorted(tags)
    updates = [e.value for e in events.Scalars("initiation/ivf_updates")]
    assert updates == sorted(updates) and updates[-1] > updates[0] > 0  # logged as it trains
    values = [e.value for e in events.Scalars("initiation/ivf_value")]
    assert all(0.0 <= v <= 1.0 for v in values)
