"""Mutation testing of the core modules with mutmut, one module at a time (``make mutate``).

Each module is mutated in its own work folder (``.mutmut/<name>/``: a copy of the packages, the
tests and a pyproject whose ``[tool.mutmut]`` section names that module and its fast, relevant
tests), so a mutant runs only those tests, and mutmut further narrows them to the tests that
execute the mutated function. The kill rate per module is printed and written to
``.mutmut/summary.json``; the surviving mutants of a module are listed by
``python scripts/mutate.py --survivors NAME`` (diffs: ``cd .mutmut/NAME && mutmut show KEY``).

Usage:
    python scripts/mutate.py [NAME ...] [--jobs 2]     # default: every module below
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / ".mutmut"
T, G = "tests/sb3_initsets/", "tests/gym_options/"

#: name -> (module to mutate, tests that exercise it). Fast tests only: every mutant reruns them.
MODULES: dict[str, tuple[str, list[str]]] = {
    "sum_tree": (
        "sb3_initsets/common/sum_tree.py",
        [T + "test_prioritized_buffer.py", "tests/test_properties.py"],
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
    "samplers": ("gym_options/wrappers/samplers.py", [G + "test_option_execution.py"]),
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
        [T + "test_decision.py", T + "test_optimism_settings.py"],
    ),
    "buffers": ("sb3_initsets/buffers.py", [T + "test_buffers.py"]),
    "rainbow": (
        "sb3_initsets/rainbow/rainbow.py",
        [T + "test_rainbow.py", T + "test_rainbow_loss.py"],
    ),
    "callbacks": ("sb3_initsets/callbacks.py", [T + "test_callbacks.py"]),
    "snapshots": (
        "gym_options/snapshots/base.py",
        [G + "test_domain.py", "tests/test_properties.py"],
    ),
}

CONFIG = """
[tool.mutmut]
source_paths = ["sb3_initsets/", "gym_options/"]
only_mutate = [{module!r}]
pytest_add_cli_args = ["-m", "not slow", "-p", "no:xdist", "-p", "no:cacheprovider", "-x", "-q"]
pytest_add_cli_args_test_selection = {tests}
"""


def _prepare(name: str) -> Path:
    module, tests = MODULES[name]
    work = WORK / name
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for d in ("sb3_initsets", "gym_options", "tests"):
        shutil.copytree(ROOT / d, work / d, ignore=ignore)
    pyproject = (ROOT / "pyproject.toml").read_text()
    tests_toml = json.dumps(tests)
    (work / "pyproject.toml").write_text(pyproject + CONFIG.format(module=module, tests=tests_toml))
    return work


def _mutmut(work: Path, *args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("mutmut")
    return subprocess.run([str(exe), *args], cwd=work, capture_output=True, text=True)


def run(name: str, jobs: int) -> dict[str, int]:
    work = _prepare(name)
    r = _mutmut(work, "run", "--max-children", str(jobs))
    if r.returncode != 0:
        print(r.stdout[-3000:], r.stderr[-3000:], file=sys.stderr)
        raise SystemExit(f"mutmut run failed for {name} (exit {r.returncode})")
    _mutmut(work, "export-cicd-stats")
    stats = json.loads((work / "mutants" / "mutmut-cicd-stats.json").read_text())
    return stats


def survivors(name: str) -> list[str]:
    out = _mutmut(WORK / name, "results").stdout
    return [line.strip() for line in out.splitlines() if line.strip().endswith(": survived")]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("names", nargs="*", help=f"modules (default all): {', '.join(MODULES)}")
    p.add_argument("--jobs", type=int, default=2, help="mutants run in parallel")
    p.add_argument("--survivors", metavar="NAME", help="list the surviving mutants of NAME")
    a = p.parse_args()
    if a.survivors:
        print("\n".join(survivors(a.survivors)))
        return
    unknown = [n for n in a.names if n not in MODULES]
    if unknown:
        raise SystemExit(f"unknown module {unknown[0]!r}; choose from {', '.join(MODULES)}")
    summary_path = WORK / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    for name in a.names or list(MODULES):
        s = run(name, a.jobs)
        # a mutant that hangs the tests (timeout) is caught too; skipped ones never ran
        killed, total = s["killed"] + s["timeout"], s["total"] - s["skipped"]
        s["kill_rate"] = killed / max(total, 1)
        summary[name] = {"module": MODULES[name][0], **s}
        summary_path.write_text(json.dumps(summary, indent=2))
        print(f"{name:20s} {MODULES[name][0]:45s} killed {killed}/{total} ({s['kill_rate']:.0%})")


if __name__ == "__main__":
    main()
