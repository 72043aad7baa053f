"""Every loader refuses a crafted pickle payload without running it (issue 17).

The payload is the classic one: ``Evil.__reduce__`` returns ``(os.system, ("touch MARKER",))``,
saved with ``torch.save``. Each loader must refuse the file with a message naming it, and the
marker file must not exist afterwards.
"""

from __future__ import annotations

import json
import os
import re
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.logger import configure

import gym_options  # noqa: F401
from sb3_initsets.callbacks import InitiationClassifierCallback, IVFCallback
from sb3_initsets.cli import main as cli_main
from sb3_initsets.common import serialization as S
from sb3_initsets.common.convert import convert
from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy
from sb3_initsets.experiments.policy import GoalPolicy
from sb3_initsets.learners import IVF, InitiationClassifier, InitiationLearner

ENV = "InitSet-FourRooms-Symbolic-v0"


class Evil:
    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _payload(path, marker, state=None) -> None:
    torch.save({"x": Evil(str(marker)), **(state or {})}, path)


def _npy_payload(path, marker) -> None:
    """An initsets header whose array member is an object array (a pickle inside .npy)."""
    S.save(path, {"a": np.zeros(3)}, kind="sb3_initsets.IVF")
    arr = np.empty(1, dtype=object)
    arr[0] = Evil(str(marker))
    with zipfile.ZipFile(path) as z:
        header = z.read("initsets.json")
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("initsets.json", header)
        with z.open("arrays/0.npy", "w") as m:
            np.lib.format.write_array(m, arr, allow_pickle=True)


@pytest.fixture
def view() -> gym.Env:
    return gym.make(ENV)


def _loaders(view):
    def callback(cls, path):
        model = DQN("MultiInputPolicy", view, buffer_size=100, policy_kwargs={"net_arch": [8]})
        model.set_logger(configure(None, [""]))
        kw = {"weighted": False} if cls is InitiationClassifierCallback else {}
        cls(save_path=path, **kw).init_callback(model)

    def policy(path):
        GoalPolicy(
            view.observation_space,
            view.action_space,
            view.unwrapped.goal_reached,
            buffer_size=100,
            net_arch=[8],
        ).load_state(str(path))

    return {
        "IVF.load": lambda p: IVF.load(p),
        "InitiationClassifier.load": lambda p: InitiationClassifier.load(p),
        "InitiationLearner.load": lambda p: InitiationLearner.load(p),
        "IVFCallback(save_path)": lambda p: callback(IVFCallback, p),
        "InitiationClassifierCallback(save_path)": lambda p: callback(
            InitiationClassifierCallback, p
        ),
        "GoalPolicy.load_state": policy,
        "serialization.load": lambda p: S.load(p, kind=None),
    }


LOADERS = [
    "IVF.load",
    "InitiationClassifier.load",
    "InitiationLearner.load",
    "IVFCallback(save_path)",
    "InitiationClassifierCallback(save_path)",
    "GoalPolicy.load_state",
    "serialization.load",
]


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("payload", ["torch.save", "npy-object"])
def test_payload_is_refused_and_never_runs(tmp_path, view, loader: str, payload: str) -> None:
    path, marker = tmp_path / "shared.pt", tmp_path / "marker"
    (_payload if payload == "torch.save" else _npy_payload)(path, marker)
    with pytest.raises(S.SerializationError, match=re.escape(str(path))) as e:
        _loaders(view)[loader](path)
    assert not marker.exists()
    if payload == "torch.save":
        assert f"initsets convert {path} --trust" in str(e.value)


def test_experiment_checkpoint_payload_is_refused(tmp_path) -> None:
    cfg = AccuracyConfig(
        env_id=ENV,
        method="binary",
        episodes=1,
        env_kwargs={"horizon": 5},
        policy_updates=0,
        ivf_updates=0,
        her_k=0,
        policy_kwargs={"buffer_size": 1000, "net_arch": [8]},
    )
    run_accuracy(cfg, tmp_path / "run", progress=False)
    (part,) = (tmp_path / "run" / "checkpoint").glob("step-*/learner.initsets")
    marker = tmp_path / "marker"
    _payload(part, marker)
    with pytest.raises(S.SerializationError, match=re.escape(str(part))):
        run_accuracy(
            AccuracyConfig(**{**cfg.__dict__, "episodes": 2}), tmp_path / "run", progress=False
        )
    assert not marker.exists()


def test_other_version_is_refused_with_the_pinned_message(tmp_path) -> None:
    p = tmp_path / "ivf.pt"
    S.save(p, {"format": "sb3_initsets.IVF/1"}, kind="sb3_initsets.IVF", kind_version=2)
    with pytest.raises(
        S.FormatError,
        match=re.escape(
            f"{p} holds a sb3_initsets.IVF of layout version 2; this release reads version 1: "
            "install the initsets release that wrote it"
        ),
    ):
        IVF.load(p)
    with pytest.raises(S.FormatError, match=re.escape(f"{p} holds a sb3_initsets.IVF, not a")):
        InitiationClassifier.load(p)


def test_convert_needs_trust_and_then_loads_safely(tmp_path, view) -> None:
    ivf = IVF(
        view.observation_space["observation"],
        view.unwrapped.goal_space,
        view.action_space,
        net_arch=(8,),
        seed=0,
    )
    o = np.random.default_rng(0).random((5, 3)).astype(np.float32)
    g = np.random.default_rng(1).random((5, 2)).astype(np.float32)
    ivf.add(o, g, np.zeros(5, np.int64), o, np.ones(5, np.float32), np.zeros(5, bool))
    old = tmp_path / "old.pt"
    torch.save(ivf.state_dict(), old)  # what the previous release wrote
    with pytest.raises(PermissionError, match="pass --trust"):
        convert(old, trust=False)
    assert cli_main(["convert", str(old)]) == 2  # refused without --trust
    assert cli_main(["convert", str(old), "--trust"]) == 0
    back = IVF.load(old)
    assert (old.parent / "old.pt.pickle-backup").exists()
    np.testing.assert_array_equal(back.value(o, g), ivf.value(o, g))
    assert back.size == 5
    assert "already a pickle-free" in convert(old, trust=True)


def test_saved_files_hold_no_pickle(tmp_path, view) -> None:
    L = InitiationLearner(
        "weighted",
        n_options=2,
        observation_space=view.observation_space["observation"],
        goal_space=view.unwrapped.goal_space,
        action_space=view.action_space,
        ivf_kwargs={"net_arch": (8,)},
        classifier_kwargs={"net_arch": (8,)},
        seed=0,
    )
    L.save(tmp_path / "l.pt")
    with zipfile.ZipFile(tmp_path / "l.pt") as z:
        names = z.namelist()
        header = json.loads(z.read("initsets.json"))
    assert not any(n.endswith(".pkl") for n in names)
    assert header["kind"] == "sb3_initsets.InitiationLearner" and header["version"] == 1
