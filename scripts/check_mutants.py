"""Run chosen test functions against chosen mutants of a ``make mutate`` work folder, in one process.

For checking that a new test kills the survivors it was written for, without a mutmut rerun:
the tests are copied into ``.mutmut/NAME/mutants/``, whose trampolined modules are imported, and
each mutant is switched on in turn (mutmut's ``set_mutant_under_test``). Only plain test
functions (no fixtures but ``tmp_path``, given a fresh temporary folder) can be run; parameters are given as strings.

Usage:
    python scripts/check_mutants.py NAME 'tests.pkg.test_mod:test_func[:param],...' KEY [KEY ...]
    python scripts/check_mutants.py eq1 tests.sb3_initsets.test_classifiers:test_equation1_weights \\
        $(python scripts/mutate.py --survivors eq1)
"""

from __future__ import annotations

import importlib
import inspect
import os
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    name, spec, keys = sys.argv[1], sys.argv[2], sys.argv[3:]
    mutants = ROOT / ".mutmut" / name / "mutants"
    if not mutants.is_dir():
        raise SystemExit(f"{mutants} does not exist; run `make mutate MUTANTS={name}` first")
    shutil.copytree(ROOT / "tests", mutants / "tests", dirs_exist_ok=True)
    os.chdir(mutants)
    # the mutated copy, not the worktree (scripts/ is sys.path[0]; drop it and the root)
    sys.path = [str(mutants)] + [p for p in sys.path[1:] if Path(p or ".").resolve() != ROOT]
    import torch
    from mutmut.mutation.trampoline import set_mutant_under_test

    import sb3_initsets

    if not Path(sb3_initsets.__file__).resolve().is_relative_to(mutants.resolve()):
        raise SystemExit(f"sb3_initsets was imported from {sb3_initsets.__file__}, not {mutants}")
    torch.set_num_threads(1)
    tests = []
    for item in spec.split(","):
        module, func, *params = item.split(":")
        mod = importlib.import_module(module)
        if not Path(mod.__file__).resolve().is_relative_to(mutants.resolve()):
            raise SystemExit(f"{module} was imported from {mod.__file__}, not from {mutants}")
        tests.append((item, getattr(mod, func), params))

    def first_failure() -> str | None:
        for item, f, params in tests:
            try:
                if "tmp_path" in inspect.signature(f).parameters:  # pytest's fixture, by hand
                    f(*params, tmp_path=Path(tempfile.mkdtemp()))
                else:
                    f(*params)
            except BaseException as e:  # noqa: BLE001 - pytest.fail raises a BaseException
                return f"{item}: {type(e).__name__}: {str(e)[:120]}"
        return None

    for key in ["", *keys]:
        set_mutant_under_test(key)
        failure = first_failure()
        print(
            f"{key or 'unmutated'}: {'KILLED by ' + failure if failure else 'passes'}", flush=True
        )


if __name__ == "__main__":
    main()
