"""`--tensorboard DIR`: per-episode scalars of the accuracy experiment, read back from the events."""

from __future__ import annotations

import csv

import pytest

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
