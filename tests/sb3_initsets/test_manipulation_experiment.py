"""The manipulation experiment: settings, bad input, a Door smoke run; slow: every task, resume,
determinism and the Lever known-answer check with the scripted controller."""

from __future__ import annotations

import json
import re
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from sb3_initsets.cli import main as cli_main
from sb3_initsets.common.rundir import RunDir, RunMismatchError
from sb3_initsets.experiments.manipulation import (
    DEFAULT_BONUS,
    ManipulationConfig,
    run_manipulation,
    run_scripted,
    scripted_episodes,
)
from sb3_initsets.experiments.manipulation_plots import compare_runs, load_run

pytest.importorskip("robosuite")

FILES = ("config.json", "episodes.csv", "evaluations.csv", "success.png")


def _tiny(**kw) -> ManipulationConfig:  # noqa: ANN003
    base = dict(
        task="door",
        method="weighted",
        steps=40,
        learning_starts=20,
        ivf_learning_starts=10,
        eval_every=1000,
        checkpoint_every=3,
        net_arch=[16],
        batch_size=8,
        gestation=1,
        horizon=20,
    )
    return ManipulationConfig.from_preset("cpu", **{**base, **kw})


def test_presets_and_defaults() -> None:
    paper = ManipulationConfig.from_preset("paper")
    assert (paper.net_arch, paper.learning_rate, paper.batch_size, paper.buffer_size) == (
        [256, 256],
        3e-4,
        256,
        1_000_000,
    )
    assert (paper.learning_starts, paper.tau, paper.exploration_std, paper.gradient_steps) == (
        1024,
        5e-3,
        0.05,
        1,
    )
    assert paper.eval_every == 250 and paper.gestation == 5 and paper.max_trajectories == 100
    cpu = ManipulationConfig.from_preset("cpu")
    differ = {k for k, v in asdict(cpu).items() if asdict(paper)[k] != v}
    assert differ == {"preset", "net_arch", "batch_size", "eval_every"}
    assert DEFAULT_BONUS == {"random": 0.0, "binary": 0.0, "weighted": 0.5, "gvf": 0.5}
    assert ManipulationConfig(method="binary", bonus=0.1).bonus_scale == 0.1


def test_bad_settings_are_refused_with_the_value() -> None:
    with pytest.raises(ValueError, match=re.escape("Unknown task 'dor'; tasks are")):
        ManipulationConfig(task="dor")
    with pytest.raises(ValueError, match=re.escape("Unknown method 'ivf'; methods are")):
        ManipulationConfig(method="ivf")
    with pytest.raises(ValueError, match=re.escape("bonus must be a number >= 0, got -0.5")):
        ManipulationConfig(bonus=-0.5)
    with pytest.raises(ValueError, match=re.escape("Unknown preset 'gpu'")):
        ManipulationConfig.from_preset("gpu")


def test_cli_refuses_bad_values_naming_them(capsys: pytest.CaptureFixture) -> None:
    argv = ["manipulation", "--task", "door", "--method", "gvf", "--out", "unused"]
    assert cli_main([*argv, "--bonus", "-1"]) == 2
    assert "bonus must be a number >= 0, got -1.0" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: unknown task / method
        cli_main(["manipulation", "--task", "dor", "--method", "gvf", "--out", "unused"])
    assert "invalid choice: 'dor'" in capsys.readouterr().err


def test_classifier_options_reach_the_learner_from_the_cli() -> None:
    from sb3_initsets.cli import _manipulation_config, build_parser
    from sb3_initsets.experiments.manipulation import make_domain, make_selector

    argv = ["manipulation", "--task", "lever", "--method", "binary", "--out", "unused"]
    args = build_parser().parse_args([*argv, "--standardize-inputs", "--label-start"])
    cfg = _manipulation_config(args, args.method, args.seed, args.task)
    assert cfg.standardize_inputs and cfg.label_start
    plain = build_parser().parse_args(argv)
    ref = _manipulation_config(plain, plain.method, plain.seed, plain.task)
    assert not ref.standardize_inputs and not ref.label_start  # the reference by default
    domain = make_domain("lever", horizon=5)
    try:
        sel = make_selector(domain, "binary", bonus=0.0, standardize_inputs=True, label_start=True)
    finally:
        domain.close()
    clf = sel.scorer.classifier
    assert clf.standardize and clf.label_start


def test_resume_with_different_settings_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """The check runs before any env is built: a checkpoint of other settings suffices."""
    RunDir(tmp_path, asdict(_tiny(seed=0)), kind="manipulation").write_checkpoint(1, {"state": {}})
    with pytest.raises(RunMismatchError, match=re.escape("seed: 0 there, 1 now")):
        run_manipulation(_tiny(seed=1), tmp_path, progress=False)
    argv = ["manipulation", "--task", "door", "--method", "binary", "--preset", "cpu"]
    assert cli_main([*argv, "--steps", "40", "--out", str(tmp_path), "--quiet"]) == 2
    assert 'method: "weighted" there, "binary" now' in capsys.readouterr().err


def test_door_smoke_run_writes_its_files_and_a_checkpoint(tmp_path: Path) -> None:
    run_manipulation(_tiny(), tmp_path, progress=False)
    for f in FILES:
        assert (tmp_path / f).exists(), f
    cfg, ep, _ = load_run(tmp_path)
    assert cfg["method"] == "weighted" and len(ep["episode"]) >= 2
    assert ep["steps"][-1] <= 40 and np.all(np.diff(ep["steps"]) > 0)
    assert set(np.unique(ep["start_state"])) <= set(range(250))
    assert np.all(ep["length"] <= 20)
    run = RunDir(tmp_path, asdict(_tiny()), kind="manipulation")
    state = run.read_checkpoint()["state"]
    assert run.resume_step() == state["wrapper"]["n_episodes"] <= len(ep["episode"])
    assert 0 < state["num_timesteps"] <= 40 and state["replay"]["n"] == state["num_timesteps"]
    assert json.loads((tmp_path / "finished.json").read_text())["steps"] == 40


# -- slow ---------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("task", ["door", "lever", "slide"])
def test_smoke_run_of_each_task_with_an_evaluation_under_two_minutes(
    task: str, tmp_path: Path
) -> None:
    t = time.perf_counter()
    run_manipulation(_tiny(task=task, steps=60, eval_every=3, horizon=10), tmp_path, progress=False)
    assert time.perf_counter() - t < 120
    _, ep, ev = load_run(tmp_path)
    assert len(ev["accuracy"]) >= 1
    assert np.all((ev["accuracy"] >= 0) & (ev["accuracy"] <= 1))
    for f in ("accuracy.png", "size.png"):
        assert (tmp_path / f).exists()


@pytest.mark.slow
def test_same_seed_identical_files_and_resume_matches_an_uninterrupted_run(
    tmp_path: Path,
) -> None:
    cfg = _tiny(steps=80, eval_every=4)
    run_manipulation(cfg, tmp_path / "a", progress=False)
    run_manipulation(cfg, tmp_path / "b", progress=False)
    # resumed: stop at 40 steps (its checkpoint), then extend to 80
    run_manipulation(_tiny(steps=40, eval_every=4), tmp_path / "c", progress=False)
    run_manipulation(cfg, tmp_path / "c", progress=False)
    for f in ("episodes.csv", "evaluations.csv"):
        a = (tmp_path / "a" / f).read_text()
        assert a == (tmp_path / "b" / f).read_text(), f
        assert a == (tmp_path / "c" / f).read_text(), f
    table = compare_runs([tmp_path / "a", tmp_path / "b"], tmp_path / "cmp")
    assert "weighted+bonus0.5" in table and (tmp_path / "cmp" / "door_success.png").exists()


@pytest.mark.slow
def test_known_answer_lever_scripted_controller() -> None:
    """The scripted controller succeeds from 78 of Lever's 250 starts (docs/manipulation.md);
    choosing by the learned (binary) initiation set must beat the random baseline's 78/250 by
    far, and the predicted set must reach accuracy > 0.8 within a few hundred episodes."""
    rollouts = scripted_episodes("lever")
    truth = np.array([e.success for e in rollouts])
    assert truth.sum() == 78
    # the cached rollouts are the controller's episodes: a fresh rollout matches bit for bit
    again = scripted_episodes("lever", [0, 131])
    for e in again:
        np.testing.assert_array_equal(
            e.next_observations, rollouts[e.start_index].next_observations
        )
    # with the reference's labelling (s_1..s_T, raw inputs) the refit classifier predicts
    # every start negative here (measured: accuracy 0.69-0.70 = the all-negative rate, see
    # docs/results-manipulation.md); labelling s_0 too and standardising the inputs passes
    # (measured seeds 0 / 1 / 2: success 0.730 / 0.860 / 0.750, best accuracy 0.868 / 0.812 /
    # 0.876; with the reference's classifier 0.420 / 0.455 / 0.325 and 0.704 / 0.700 / 0.696)
    kw = {"standardize": True, "label_start": True}
    res = run_scripted(
        "lever", "binary", episodes=300, rollouts=rollouts, seed=0, classifier_kwargs=kw
    )
    assert res.success_rate(100, 300) > 0.6  # random: 78 / 250 = 0.312
    assert max(res.accuracy) > 0.8
    rnd = run_scripted("lever", "random", episodes=300, rollouts=rollouts, seed=0)
    assert abs(rnd.success_rate() - 0.312) < 0.1
