"""``initsets --version`` and ``--threads`` on every command (nested ones included)."""

from __future__ import annotations

import re

import pytest
import torch

import gym_options
from sb3_initsets import cli


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"initsets {gym_options.__version__}"


@pytest.mark.parametrize(
    "argv",
    [
        ["accuracy", "--method", "gvf", "--out", "x"],
        ["dsc", "--out", "x"],
        ["manipulation", "--task", "door", "--method", "weighted", "--out", "x"],
        ["sweep", "accuracy", "--methods", "gvf", "--out", "x"],
        ["demo"],
    ],
    ids=lambda a: " ".join(a[:2]),
)
def test_threads_before_or_after_the_command(argv: list[str]) -> None:
    p = cli.build_parser()
    assert p.parse_args(argv).threads == 1  # the default: single-threaded
    assert p.parse_args(["--threads", "3", *argv]).threads == 3
    assert p.parse_args([*argv, "--threads", "2"]).threads == 2


def test_bad_threads_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        cli.main(["--threads", "0", "demo"])
    assert e.value.code == 2
    assert re.search(r"--threads: .*must be >= 1, got 0", capsys.readouterr().err)


def test_threads_reach_torch_and_the_experiments(monkeypatch, tmp_path) -> None:
    from sb3_initsets.skill_chaining import experiment

    seen: dict = {}

    def fake_run_dsc(*args, **kwargs):
        seen.update(kwargs)
        raise ValueError("stop here")  # reported as a CLI error, exit 2

    monkeypatch.setattr(experiment, "run_dsc", fake_run_dsc)
    before = torch.get_num_threads()
    try:
        assert cli.main(["dsc", "--out", str(tmp_path), "--threads", "3"]) == 2
        assert torch.get_num_threads() == 3 and seen["torch_threads"] == 3
    finally:
        torch.set_num_threads(before)
    args = cli.build_parser().parse_args(["accuracy", "--method", "gvf", "--out", "x"])
    args.threads = 4
    assert cli._config(args, "gvf", 0).torch_threads == 4  # run_accuracy sets it
