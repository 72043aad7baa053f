"""Package-level behaviour: registration, lazy extras, doctests of the public examples."""

from __future__ import annotations

import doctest
import re
import subprocess
import sys

import pytest
from gymnasium.error import DependencyNotInstalled

import gym_options
from gym_options import domain, options, task_episode
from gym_options.domains import point_maze
from gym_options.errors import require
from gym_options.wrappers import option_execution


def test_every_id_is_registered() -> None:
    import gymnasium as gym

    for env_id in gym_options.ENV_IDS:
        assert env_id in gym.registry


def test_import_needs_only_gymnasium_and_numpy() -> None:
    code = (
        "import sys; import gym_options; "
        "bad = [m for m in ('torch', 'stable_baselines3', 'minigrid', 'ale_py', 'mujoco', 'robosuite') if m in sys.modules]; "
        "print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_missing_extra_names_the_pip_command(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)  # makes `import minigrid` fail
    monkeypatch.setitem(sys.modules, "minigrid.envs", None)
    with pytest.raises(
        DependencyNotInstalled, match=re.escape('run pip install "initsets[minigrid]"')
    ):
        require("minigrid.envs", "minigrid")


@pytest.mark.parametrize(
    "module", [gym_options, domain, options, option_execution, task_episode, point_maze]
)
def test_docstring_examples_run(module) -> None:
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_readme_python_examples_run() -> None:
    """The README's Python snippets, run in order as a user would paste them."""
    from pathlib import Path

    src = (Path(__file__).parents[2] / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", src, re.S)
    assert len(blocks) >= 2
    ns: dict = {}
    for block in blocks:
        exec(block, ns)  # noqa: S102
    assert ns["values"].shape == (1,) and 0.0 <= float(ns["values"][0]) <= 1.0
