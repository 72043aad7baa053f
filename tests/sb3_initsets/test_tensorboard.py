"""TensorBoard scalars, read back from the event files: the accuracy experiment's
``--tensorboard DIR`` and SB3's ``tensorboard_log`` with the initiation callbacks."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import pytest

import gym_options  # noqa: F401 - registers InitSet-*
from sb3_initsets.cli import main as cli_main

pytest.importorskip("tensorboard")


def _scalars(log_dir) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}


def test_accuracy_run_writes_the_named_scalars(tmp_path) -> None:
    out, tb = tmp_path / "run", tmp_path / "tb"
    argv = ["accuracy", "--method", "gvf", "--episodes", "2", "--horizon", "10"]
    argv += ["--n-envs", "0", "--out", str(out), "--tensorboard", str(tb)]
    assert cli_main(argv) == 0
    sc = _scalars(tb)
    options = ["accuracy", "true_size", "predicted_size"]
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    names = sorted({r["option"] for r in rows})
    assert len(names) == 5  # four options and "all"
    for r in rows:  # every per-option and overall number of metrics.csv, at its episode
        for key in options:
            step, value = sc[f"{key}/{r['option']}"][int(r["episode"])]
            assert step == int(r["episode"])
            assert value == pytest.approx(float(r[key]), abs=1e-6)
    for tag in ["success/all", "train/policy_loss", "train/ivf_loss", "train/ivf_value"]:
        assert [s for s, _ in sc[tag]] == [0, 1], tag
    assert sc["success/all"][-1][1] == pytest.approx(sc["true_size/all"][-1][1], abs=1e-6)
    assert "train/ivf_td_error" in sc and "train/ivf_target" in sc


def test_tensorboard_log_has_initiation_scalars(tmp_path: Path) -> None:
    from stable_baselines3 import DQN

    from sb3_initsets.callbacks import InitiationClassifierCallback, IVFCallback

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
    sc = _scalars(run_dir)
    expected = {
        "initiation/ivf_loss",
        "initiation/ivf_value",
        "initiation/ivf_updates",
        "initiation/rollout_success_rate",
        "initiation/n_negative",  # logged at every classifier refit
    }
    assert expected <= set(sc), sorted(sc)
    updates = [v for _, v in sc["initiation/ivf_updates"]]
    assert updates == sorted(updates) and updates[-1] > updates[0] > 0  # logged as it trains
    assert all(0.0 <= v <= 1.0 for _, v in sc["initiation/ivf_value"])
