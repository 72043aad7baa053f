"""`initsets compare DIR...` on the run directories of every experiment, told apart by their files.

Real tiny runs of `initsets dsc`, `initsets manipulation` (its run function: the command has no
--set for tiny nets) and `initsets accuracy`; the aggregates are checked against the curves read
back from each run's own files, the evaluation curves of manipulation runs on written files (an
evaluation of a real run takes 10-30 s). A mix of experiments is refused naming the directories.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from sb3_initsets.cli import main as cli_main
from sb3_initsets.experiments import stats
from sb3_initsets.experiments.registry import detect_experiment
from tests.sb3_initsets.test_sweep_experiments import (
    DSC_FLAGS,
    MANIP_TINY,
    _fake_manipulation_run,
)

pytest.importorskip("rliable")

PLOTS = ["compare_aggregates.png", "compare_poi.png", "compare_profiles.png"]


def _rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    return {(r["method"], r["metric"]): r for r in csv.DictReader(open(path))}


def _dsc_run(d: Path, method: str, seed: int) -> Path:
    argv = ["dsc", "--method", method, "--seed", str(seed), *DSC_FLAGS, "--no-progress"]
    assert cli_main([*argv, "--out", str(d)]) == 0
    return d


def _eval_success(d: Path) -> list[float]:
    rows = [json.loads(line) for line in (d / "episodes.jsonl").read_text().splitlines()]
    return [float(r["success"]) for r in rows if r["kind"] == "eval"]


def test_compare_aggregates_dsc_run_dirs(tmp_path, capsys) -> None:
    runs = tmp_path / "runs"
    dirs = {
        (m, s): _dsc_run(runs / f"{m}-seed{s}", m, s)
        for m in ("binary", "weighted")
        for s in (0, 1)
    }
    (runs / "notes").mkdir()  # a folder a glob catches that holds no run: skipped, named
    capsys.readouterr()
    out = tmp_path / "cmp"
    argv = ["compare", *sorted(map(str, runs.iterdir())), "--out", str(out), "--reps", "100"]
    assert cli_main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("dsc experiment: 4 run(s) (skipped, no run in them: ")
    assert str(runs / "notes") in text.splitlines()[0]
    assert "IQM eval_success" in text and "binary > weighted" in text
    rows = _rows(out / "compare.csv")
    curves = list(csv.DictReader(open(out / "compare_curves.csv")))
    for m in ("binary", "weighted"):
        evals = [_eval_success(dirs[(m, s)]) for s in (0, 1)]
        assert len(evals[0]) == len(evals[1]) >= 2  # eval_every 2 over 4 episodes
        final = np.array([[e[-1]] for e in evals])
        r = rows[(m, "eval_success")]
        assert (r["runs"], r["tasks"]) == ("2", "1")
        assert float(r["mean"]) == pytest.approx(final.mean())
        assert float(r["iqm"]) == pytest.approx(stats.iqm(final))
        mine = [c for c in curves if c["method"] == m]
        assert len(mine) == len(evals[0])
        for ep, c in enumerate(mine):
            assert float(c["mean"]) == pytest.approx(np.mean([e[ep] for e in evals]))
    for f in ["compare_eval_success.png", *PLOTS]:
        assert (out / f).stat().st_size > 0
    (poi,) = list(csv.DictReader(open(out / "compare_poi.csv")))
    assert (poi["x"], poi["y"], poi["metric"]) == ("binary", "weighted", "eval_success")
    a, b = ([_eval_success(dirs[(m, s)])[-1] for s in (0, 1)] for m in ("binary", "weighted"))
    wins = sum((x > y) + 0.5 * (x == y) for x in a for y in b) / 4
    assert float(poi["p_x_better"]) == pytest.approx(wins)


def test_compare_aggregates_manipulation_run_dirs(tmp_path, capsys) -> None:
    pytest.importorskip("robosuite")
    from sb3_initsets.experiments.manipulation import ManipulationConfig, run_manipulation
    from sb3_initsets.experiments.manipulation_plots import _window, moving_average

    runs = tmp_path / "runs"
    finals = {}
    for m in ("random", "weighted"):
        for s in (0,):  # one seed each: a run takes seconds (the fake runs below have two)
            cfg = ManipulationConfig.from_preset(
                "cpu", task="door", method=m, seed=s, steps=20, **MANIP_TINY
            )
            d = run_manipulation(cfg, runs / f"{m}-seed{s}", progress=False)
            assert detect_experiment(d) == "manipulation"
            ep = list(csv.DictReader(open(d / "episodes.csv")))
            success = np.array([float(r["success"]) for r in ep])
            finals.setdefault(m, []).append(moving_average(success, _window(len(success)))[-1])
    out = tmp_path / "cmp"
    argv = ["compare", *sorted(map(str, runs.iterdir())), "--out", str(out), "--reps", "100"]
    assert cli_main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("manipulation experiment: 2 run(s)\n")
    assert "IQM success" in text and "random > weighted" in text
    assert "no run has values of ['accuracy', 'true_size']: left out" in text  # no evaluation
    rows = _rows(out / "compare.csv")
    for m, v in finals.items():
        r = rows[(m, "success")]
        assert (r["runs"], r["tasks"]) == ("1", "1")
        assert float(r["mean"]) == pytest.approx(np.mean(v))
    for f in ["compare_success.png", *PLOTS]:
        assert (out / f).stat().st_size > 0

    # evaluation curves (accuracy, true size), grouped by the bonus scale the runs set
    base = json.loads((runs / "random-seed0" / "config.json").read_text())
    # random seed 1 evaluated 3 times: its score is its own last value, the curves stop at 2
    acc = {("random", 0): [0.2, 0.4], ("random", 1): [0.3, 0.5, 0.1], ("gvf", 0): [0.5, 0.9]}
    acc[("gvf", 1)] = [0.6, 0.7]
    evdirs = []
    for (m, s), a in acc.items():
        cfg = {**base, "method": m, "seed": s, "bonus": 0.25 if m == "gvf" else None}
        evdirs.append(tmp_path / "ev" / f"{m}{s}")
        _fake_manipulation_run(evdirs[-1], cfg, [s, 1, 0, 1], a)
    assert cli_main(["compare", *map(str, evdirs), "--out", str(out), "--reps", "100"]) == 0
    text = capsys.readouterr().out
    assert "gvf c=0.25" in text and "IQM accuracy" in text and "left out" not in text
    rows = _rows(out / "compare.csv")
    assert float(rows[("gvf c=0.25", "accuracy")]["mean"]) == pytest.approx(0.8)
    assert float(rows[("random", "accuracy")]["mean"]) == pytest.approx((0.4 + 0.1) / 2)
    assert float(rows[("random", "true_size")]["mean"]) == pytest.approx((0.2 + 0.05) / 2)
    curves = list(csv.DictReader(open(out / "compare_curves.csv")))
    mine = [c for c in curves if c["method"] == "random" and c["metric"] == "accuracy"]
    assert [float(c["mean"]) for c in mine] == pytest.approx([0.25, 0.45])
    assert (out / "compare_accuracy.png").stat().st_size > 0


def test_compare_refuses_a_mix_of_experiments_naming_the_dirs(tmp_path, capsys) -> None:
    acc = tmp_path / "acc-binary"
    argv = ["accuracy", "--method", "binary", "--episodes", "1", "--horizon", "10"]
    assert cli_main([*argv, "--out", str(acc)]) == 0
    dsc = _dsc_run(tmp_path / "dsc-binary", "binary", 0)
    assert (detect_experiment(acc), detect_experiment(dsc)) == ("accuracy", "dsc")
    capsys.readouterr()
    out = tmp_path / "cmp"
    assert cli_main(["compare", str(acc), str(dsc), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the runs are of different experiments" in err
    assert f"accuracy: {acc}" in err and f"dsc: {dsc}" in err
    assert not (out / "compare.csv").exists()

    assert cli_main(["compare", str(acc), "--out", str(out), "--reps", "50"]) == 0
    assert capsys.readouterr().out.startswith("accuracy experiment: 1 run(s)\n")

    both = tmp_path / "both"  # one folder holding two experiments' files
    shutil.copytree(acc, both)
    shutil.copy(dsc / "episodes.jsonl", both)
    assert cli_main(["compare", str(both), "--out", str(out)]) == 2
    assert (
        "holds the files of several experiments: metrics.json (accuracy), episodes.jsonl (dsc)"
        in (capsys.readouterr().err)
    )
    assert cli_main(["compare", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no run directories among" in capsys.readouterr().err
