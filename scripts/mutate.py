"""Mutation testing of the core modules with mutmut, one module at a time (``make mutate``).

Each module is mutated in its own work folder (``.mutmut/<name>/``: a copy of the packages, the
tests and a pyproject whose ``[tool.mutmut]`` section names that module and its fast, relevant
tests), so a mutant runs only those tests, and mutmut further narrows them to the tests that
execute the mutated function. The kill rate per module is printed and written to
``.mutmut/summary.json``; the surviving mutants of a module are listed by
``python scripts/mutate.py --survivors NAME`` (diffs: ``cd .mutmut/NAME && mutmut show KEY``).

A module's results are kept between runs (mutmut reruns only the mutants whose function, or
whose tests, changed), so a run stopped by ``--minutes`` resumes where it stopped; ``--fresh``
starts the module over. ``NAME:GLOB`` runs only the not-yet-checked mutants whose key matches
GLOB (comma-separated globs over keys like
``sb3_initsets.rainbow.rainbow.xǁRainbowDQNǁtrain__mutmut_7``), e.g. ``rainbow:*ǁtrain__*``.
The focused targets (``FOCUSED``: ``c51``, ``eq1``, ``bonus``, ``ivf_target``, ``per``) carry
their own globs and a short test list, and are counted over their globs only. mutmut's own
output goes to ``.mutmut/NAME/mutmut.log``.

Usage:
    python scripts/mutate.py [NAME[:GLOB] ...] [--jobs 2] [--minutes M] [--fresh]
    python scripts/mutate.py --report [NAME ...]    # per-function counts of what has run
    python scripts/mutate.py --survivors NAME
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / ".mutmut"
T, G = "tests/sb3_initsets/", "tests/gym_options/"

#: name -> (module to mutate, tests that exercise it). Fast tests only: every mutant reruns them.
MODULES: dict[str, tuple[str, list[str]]] = {
    "sum_tree": (
        "sb3_initsets/common/sum_tree.py",
        [T + "test_sum_tree.py", T + "test_prioritized_buffer.py", "tests/test_properties.py"],
    ),
    "prioritized_buffer": (
        "sb3_initsets/common/prioritized_buffer.py",
        [T + "test_prioritized_buffer.py", "tests/test_properties.py", T + "test_rainbow_loss.py"],
    ),
    "options_mdp": (
        "gym_options/wrappers/options_mdp.py",
        [G + "test_options_mdp.py", G + "test_options_mdp_returns.py"],
    ),
    "option_execution": (
        "gym_options/wrappers/option_execution.py",
        [G + "test_option_execution.py"],
    ),
    "samplers": (
        "gym_options/wrappers/samplers.py",
        [G + "test_samplers.py", G + "test_option_execution.py"],
    ),
    "rollouts": (
        "sb3_initsets/experiments/rollouts.py",
        [
            T + "test_rollouts.py",
            T + "test_accuracy.py::test_bookkeeping_against_known_learner_and_policy",
        ],
    ),
    "optimism": (
        "sb3_initsets/learners/optimism.py",
        [T + "test_optimism.py", T + "test_optimism_settings.py", T + "test_decision.py"],
    ),
    "decision": ("sb3_initsets/learners/decision.py", [T + "test_decision.py"]),
    "ivf": (
        "sb3_initsets/learners/ivf.py",
        [T + "test_ivf.py", T + "test_ivf_loss.py", T + "test_optimism_settings.py"],
    ),
    "classifiers": (
        "sb3_initsets/learners/classifiers.py",
        [T + "test_classifiers.py", "tests/test_properties.py"],
    ),
    "learner": (
        "sb3_initsets/learners/learner.py",
        [T + "test_decision.py", T + "test_optimism_settings.py", T + "test_learner.py"],
    ),
    "buffers": ("sb3_initsets/buffers.py", [T + "test_buffers.py"]),
    "rainbow": (
        "sb3_initsets/rainbow/rainbow.py",
        # the CartPole learning test (17 s) kills nothing the fast ones miss
        [T + "test_rainbow.py", T + "test_rainbow_loss.py"]
        + ["--deselect", T + "test_rainbow.py::test_learns_cartpole"],
    ),
    "callbacks": (
        "sb3_initsets/callbacks.py",
        # the tensorboard accuracy run (33 s) and the learning test (15 s) are left out
        [
            T + "test_callbacks.py",
            T + "test_nstep.py",
            T + "test_ivf_time_left.py",
            T + "test_safe_loading.py",
            T + "test_tensorboard.py::test_tensorboard_log_has_initiation_scalars",
        ],
    ),
    "policy": (
        "sb3_initsets/experiments/policy.py",
        [T + "test_policy.py", T + "test_rainbow_protocol_replay.py"],
    ),
    "accuracy_result": (
        "sb3_initsets/experiments/accuracy_result.py",
        [
            T + "test_accuracy.py::test_bookkeeping_against_known_learner_and_policy",
            T
            + "test_accuracy.py::test_recall_specificity_and_balanced_accuracy_count_the_scored_pairs",
            T + "test_accuracy.py::test_metrics_json_holds_the_rates_and_null_where_undefined",
            T + "test_accuracy.py::test_rows_table_and_metrics_files_of_a_hand_made_result",
            T + "test_accuracy.py::test_same_seed_same_csv_and_resume",
        ],
    ),
    "snapshots": (
        "gym_options/snapshots/base.py",
        [G + "test_domain.py", "tests/test_properties.py"],
    ),
    # base.py has no mutants (mutmut 3.10 skips the decorated Snapshot class; the backend's
    # methods are abstract): the MiniGrid backend is the snapshot code FourRooms runs
    "snapshots_minigrid": (
        "gym_options/snapshots/minigrid.py",
        [G + "test_domain.py", "tests/test_properties.py"],
    ),
    "snapshots_ale": ("gym_options/snapshots/ale.py", [G + "test_snapshots_ale.py"]),
    "snapshots_mujoco": ("gym_options/snapshots/mujoco.py", [G + "test_snapshots_mujoco.py"]),
    "snapshots_robosuite": (
        "gym_options/snapshots/robosuite.py",
        [G + "test_snapshots_robosuite.py"],
    ),
}

#: Focused targets: name -> (module, the few tests that pin it, globs of the mutants to run).
#: One function or a few, with a short test list, so a run fits a busy machine; the issue's
#: list of behaviours (weights in the losses, the C51 projection, Equation 1, bonuses, targets).
FOCUSED: dict[str, tuple[str, list[str], str]] = {
    "c51": (
        "sb3_initsets/rainbow/rainbow.py",
        [
            T + "test_rainbow.py::test_categorical_projection_is_exact_on_hand_computed_cases",
            T + "test_rainbow_loss.py::test_train_step_descends_the_hand_computed_loss",
        ],
        "*categorical_projection*",
    ),
    "eq1": (
        "sb3_initsets/learners/classifiers.py",
        [
            T + "test_classifiers.py::test_equation1_weights",
            T + "test_classifiers.py::test_minority_class_is_boosted_by_the_class_ratio",
            T + "test_classifiers.py::test_weighted_loss_equals_hand_computed_value",
            T + "test_classifiers.py::test_example_weights_combine_equation1_and_balance",
            "tests/test_properties.py::test_equation1_weights_elementwise",
        ],
        "*equation1_weights*,*class_balance*,*weighted_bce*,*example_weights*",
    ),
    "bonus": (
        "sb3_initsets/learners/optimism.py",
        [T + "test_optimism.py", T + "test_optimism_settings.py"],
        "*",
    ),
    "ivf_target": (
        "sb3_initsets/learners/ivf.py",
        [
            T + "test_ivf_loss.py",
            T + "test_ivf.py::test_td_target_is_cumulant_plus_discounted_target_value",
            T + "test_ivf.py::"
            "test_prioritized_update_writes_the_td_error_priorities_and_keeps_the_max_for_new_rows",
        ],
        "*ǁ_step__*,*ǁ_gather__*,*ǁ_q__*,*ǁ_policy_actions__*",
    ),
    "per": (
        "sb3_initsets/common/prioritized_buffer.py",
        [
            T + "test_prioritized_buffer.py",
            "tests/test_properties.py::test_n_step_windows_over_random_episode_ends_and_wrap_around",
        ],
        "*_n_step_targets*,*update_priorities*,*_sample_slots*,*ǁsample__*",
    ),
}
TARGETS = {**MODULES, **{k: (m, t) for k, (m, t, _) in FOCUSED.items()}}

CONFIG = """
[tool.mutmut]
source_paths = ["sb3_initsets/", "gym_options/"]
only_mutate = [{module!r}]
pytest_add_cli_args = ["-m", "not slow", "-p", "no:xdist", "-p", "no:cacheprovider", "-x", "-q"]
pytest_add_cli_args_test_selection = {tests}
"""

#: mutmut's statuses, grouped for the kill rate. A timeout (SIGXCPU after mutmut's CPU-time
#: limit) or a crash counts as caught; "no tests" (no selected test runs the function) as survived.
CAUGHT = {"killed", "timeout", "segfault", "caught by type check"}
MISSED = {"survived", "no tests", "suspicious"}
EXIT = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped"}
EXIT |= {35: "suspicious", 36: "timeout", 37: "caught by type check", -24: "timeout"}
EXIT |= {24: "timeout", 152: "timeout", 255: "timeout", -11: "segfault", -9: "segfault"}


def _prepare(name: str, fresh: bool) -> Path:
    """The module's work folder; its ``mutants/`` (mutmut's cached results) survives unless fresh."""
    module, tests = TARGETS[name]
    work = WORK / name
    if fresh and work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for d in ("sb3_initsets", "gym_options", "tests"):
        if (work / d).exists():
            shutil.rmtree(work / d)
        shutil.copytree(ROOT / d, work / d, ignore=ignore)
    pyproject = (ROOT / "pyproject.toml").read_text()
    tests_toml = json.dumps(tests)
    (work / "pyproject.toml").write_text(pyproject + CONFIG.format(module=module, tests=tests_toml))
    return work


def results(name: str) -> dict[str, str]:
    """mutant key -> status, for every mutant of the module generated so far ("not checked" if
    it has not run)."""
    meta = WORK / name / "mutants" / (TARGETS[name][0] + ".meta")
    if not meta.exists():
        return {}
    for _ in range(10):  # mutmut may be rewriting it
        try:
            codes = json.loads(meta.read_text())["exit_code_by_key"]
            break
        except json.JSONDecodeError:
            time.sleep(0.5)
    else:
        raise SystemExit(f"{meta} is not valid JSON")
    globs = FOCUSED[name][2].split(",") if name in FOCUSED else ["*"]
    return {
        k: "not checked" if v is None else EXIT.get(v, "suspicious")
        for k, v in codes.items()
        if any(fnmatch.fnmatchcase(k, g) for g in globs)
    }


def function_of(key: str) -> str:
    """``pkg.mod.xǁClassǁmethod__mutmut_7`` -> ``Class.method``; ``pkg.mod.x_f__mutmut_2`` -> ``f``."""
    f = key.rsplit(".", 1)[-1].rsplit("__mutmut_", 1)[0]
    return f[2:].replace("ǁ", ".") if f.startswith("xǁ") else f.removeprefix("x_")


def summarize(res: dict[str, str]) -> dict[str, int | float]:
    c = Counter(res.values())
    caught, missed = sum(c[s] for s in CAUGHT), sum(c[s] for s in MISSED)
    checked = caught + missed
    return {
        "mutants": len(res),
        "checked": checked,
        "killed": caught,
        "survived": missed,
        "not_checked": len(res) - checked - c["skipped"],
        "kill_rate": round(caught / checked, 4) if checked else float("nan"),
    }


def run(name: str, pattern: str | None, jobs: int, minutes: float | None, fresh: bool) -> None:
    work = _prepare(name, fresh)
    args = ["run", "--max-children", str(jobs)]
    if pattern:
        # mutmut reruns a named mutant even when it has a result: name only the unchecked ones
        globs, res = pattern.split(","), results(name)
        keys = [
            k
            for k, s in res.items()
            if s == "not checked" and any(fnmatch.fnmatchcase(k, g) for g in globs)
        ]
        if res and not keys:
            print(f"{name}: no unchecked mutant matches {pattern!r}")
            return
        args += keys or globs
    exe = Path(sys.executable).with_name("mutmut")
    with open(work / "mutmut.log", "a") as log:
        p = subprocess.Popen(
            [str(exe), *args],
            cwd=work,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            # a job started with & ignores SIGINT, and mutmut would inherit that: restore it
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        stopped = False
        try:
            p.wait(timeout=None if minutes is None else minutes * 60)
        except subprocess.TimeoutExpired:
            # Ctrl-C: mutmut stops its workers and keeps every result it has; the rest stay unchecked
            os.killpg(p.pid, signal.SIGINT)
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:  # results are saved per mutant: little is lost
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            print(f"{name}: stopped after {minutes} min (time box)")
            stopped = True
    if (p.returncode != 0 and not stopped) or not results(name):
        tail = (work / "mutmut.log").read_text()[-3000:]
        raise SystemExit(f"mutmut run failed for {name} (exit {p.returncode}):\n{tail}")


def report(name: str) -> str:
    res = results(name)
    lines = [f"{name} ({TARGETS[name][0]}): {_fmt(summarize(res))}"]
    by_function: dict[str, dict[str, str]] = {}
    for k, s in res.items():
        by_function.setdefault(function_of(k), {})[k] = s
    for f, r in sorted(by_function.items()):
        lines.append(f"    {f:45s} {_fmt(summarize(r))}")
    return "\n".join(lines)


def _fmt(s: dict) -> str:
    rate = "-" if s["checked"] == 0 else f"{s['kill_rate']:.0%}"
    return (
        f"killed {s['killed']}/{s['checked']} ({rate}), "
        f"{s['not_checked']} of {s['mutants']} not run"
    )


def survivors(name: str) -> list[str]:
    return sorted(k for k, s in results(name).items() if s in MISSED)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument(
        "names", nargs="*", help=f"NAME or NAME:GLOB (default: every module): {', '.join(TARGETS)}"
    )
    p.add_argument("--jobs", type=int, default=2, help="mutants run in parallel")
    p.add_argument("--minutes", type=float, help="time box per module (it resumes next time)")
    p.add_argument("--fresh", action="store_true", help="drop the modules' cached results")
    p.add_argument("--survivors", metavar="NAME", help="list the surviving mutants of NAME")
    p.add_argument("--report", action="store_true", help="per-function counts, runs nothing")
    a = p.parse_args()
    if a.survivors:
        print("\n".join(survivors(a.survivors)))
        return
    targets = [(n.partition(":")[0], n.partition(":")[2] or None) for n in a.names]
    unknown = [n for n, _ in targets if n not in TARGETS]
    if unknown:
        raise SystemExit(f"unknown target {unknown[0]!r}; choose from {', '.join(TARGETS)}")
    targets = [(n, g or (FOCUSED[n][2] if n in FOCUSED else None)) for n, g in targets]
    targets = targets or [(n, None) for n in MODULES]
    if a.report:
        print("\n".join(report(n) for n, _ in targets if results(n)))
        return
    summary_path = WORK / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    for name, pattern in targets:
        run(name, pattern, a.jobs, a.minutes, a.fresh)
        summary[name] = {"module": TARGETS[name][0], "mutants_run": pattern or "*"}
        summary[name] |= summarize(results(name))
        summary_path.write_text(json.dumps(summary, indent=2))
        print(report(name).splitlines()[0])


if __name__ == "__main__":
    main()
