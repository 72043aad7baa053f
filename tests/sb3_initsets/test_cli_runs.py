"""The CLI and the accuracy run directory (issue 16): early refusals, clean errors, resumption."""

from __future__ import annotations

import json
import re
import shutil
import time

import gymnasium as gym
import pytest

from sb3_initsets.cli import main as cli_main
from sb3_initsets.common.rundir import RunMismatchError
from sb3_initsets.experiments import accuracy as A
from sb3_initsets.experiments import accuracy_checks
from sb3_initsets.experiments.accuracy import AccuracyConfig, run_accuracy

ENV = "InitSet-FourRooms-Symbolic-v0"
TINY = ["--episodes", "1", "--horizon", "5", "--n-envs", "0"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--env", "InitSet-Foo-v0"], "Unknown env id 'InitSet-Foo-v0'"),
        (["--episodes", "0"], "argument --episodes: must be >= 1, got 0"),
        (["--n-envs", "-5"], "argument --n-envs: must be >= 0, got -5"),
        (["--horizon", "0"], "argument --horizon: must be >= 1, got 0"),
        (["--preset", "fast"], "argument --preset: invalid choice: 'fast'"),
        (["--seed", "x"], "argument --seed: expected an integer, got 'x'"),
        (["--checkpoint-every", "2", "--no-checkpoint"], "not allowed with argument"),
    ],
)
def test_bad_flags_exit_2_without_traceback(tmp_path, capsys, argv, message) -> None:
    with pytest.raises(SystemExit) as e:  # argparse's own refusals exit too
        code = cli_main(["accuracy", "--out", str(tmp_path / "r"), *argv])
        raise SystemExit(code)
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_main_refuses_conflicting_env_flags(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        cli_main(["main", "--image", "--montezuma"])
    assert e.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
    assert cli_main(["main", "--montezuma", "--env", "InitSet-FourRooms-v0"]) == 2
    assert "drop --env InitSet-FourRooms-v0 or --montezuma" in capsys.readouterr().err


def test_help_shows_defaults(capsys) -> None:
    with pytest.raises(SystemExit):
        cli_main(["accuracy", "--help"])
    out = capsys.readouterr().out
    assert "(default: cpu)" in out and "(default: weighted)" in out


def test_continuous_domain_refused_at_once_without_building_envs(monkeypatch, capsys) -> None:
    built = []
    monkeypatch.setattr(gym, "make", lambda *a, **k: built.append(a) or pytest.fail("built"))
    t = time.perf_counter()
    code = cli_main(["accuracy", "--env", "InitSet-Door-v0", "--out", "unused", *TINY])
    assert time.perf_counter() - t < 10 and code == 2 and not built
    err = capsys.readouterr().err
    assert "InitSet-Door-v0 has continuous actions" in err and "docs/manipulation.md" in err
    assert "Traceback" not in err


def test_mismatched_checkpoint_refused_and_fewer_episodes_kept(tmp_path, capsys) -> None:
    gvf = tmp_path / "gvf"
    assert cli_main(["accuracy", "--method", "gvf", "--out", str(gvf), *TINY]) == 0
    assert "checkpoint: " in capsys.readouterr().out  # the size is reported
    # the case: a gvf checkpoint/ copied into a binary run folder
    binary = tmp_path / "binary"
    assert cli_main(["accuracy", "--method", "binary", "--out", str(binary), *TINY]) == 0
    before = {p.name: p.read_bytes() for p in binary.iterdir() if p.is_file()}
    shutil.rmtree(binary / "checkpoint")
    shutil.copytree(gvf / "checkpoint", binary / "checkpoint")
    more = ["accuracy", "--method", "binary", "--out", str(binary), *TINY[2:], "--episodes", "2"]
    assert cli_main(more) == 2
    err = capsys.readouterr().err
    assert re.search(r"other settings \(method: \"gvf\" there, \"binary\" now\)", err), err
    assert "another --out" in err and "--no-resume" in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in binary.iterdir() if p.is_file()} == before


def test_fewer_episodes_than_held_is_refused_and_files_stay(tmp_path) -> None:
    cfg = AccuracyConfig(
        env_id=ENV,
        method="random",
        episodes=3,
        env_kwargs={"horizon": 5},
        start_state_stride=13,
        n_envs=0,
    )
    run_accuracy(cfg, tmp_path, progress=False)
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with pytest.raises(RunMismatchError, match=re.escape("holds 3 finished episodes, more than")):
        run_accuracy(AccuracyConfig(**{**cfg.__dict__, "episodes": 2}), tmp_path, progress=False)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == files
    assert json.loads((tmp_path / "metrics.json").read_text())["episodes_done"] == 3


def test_ctrl_c_exits_130_with_a_resume_hint_and_resumes(tmp_path, monkeypatch, capsys) -> None:
    calls = {"n": 0}
    real = A.write_checkpoint

    def interrupt_second(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(A, "write_checkpoint", interrupt_second)
    argv = ["accuracy", "--method", "random", "--out", str(tmp_path), *TINY[2:], "--episodes", "3"]
    assert cli_main(argv) == 130
    err = capsys.readouterr().err
    assert "rerun the same command to resume" in err and "Traceback" not in err
    monkeypatch.undo()
    assert cli_main(argv) == 0
    assert json.loads((tmp_path / "metrics.json").read_text())["episodes_done"] == 3


def test_bad_config_values_are_refused() -> None:
    with pytest.raises(
        ValueError, match=re.escape("ivf_updates_min must be an integer >= 0, got -1")
    ):
        AccuracyConfig(ivf_updates_min=-1, ivf_updates_max=0)
    with pytest.raises(ValueError, match=re.escape("epsilon_end must be in [0, 1], got 2")):
        AccuracyConfig(epsilon_end=2)


def test_n_envs_shrinks_to_fit_memory(monkeypatch) -> None:
    monkeypatch.setattr(accuracy_checks, "available_bytes", lambda: 1000 * 2**20)
    cfg = AccuracyConfig(env_id=ENV)
    with pytest.warns(UserWarning, match="would not fit in the 1049 MB available; stepping 7"):
        assert accuracy_checks.fit_n_envs(cfg, 256, 90 * 2**20) == 7  # 0.7 * 1000 / 90 = 7.8
    with pytest.raises(MemoryError, match="took 2097 MB and only 1049 MB are available"):
        accuracy_checks.fit_n_envs(cfg, 4, 2000 * 2**20)
    assert accuracy_checks.fit_n_envs(cfg, 4, 2**20) == 4
