"""Every example runs end to end on a tiny budget, and documents its full-budget output."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[1] / "examples"


def load(name: str):
    if str(EXAMPLES) not in sys.path:  # as `python examples/x.py` has it: examples/_common
        sys.path.append(str(EXAMPLES))
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.py")), ids=lambda p: p.stem)
def test_example_documents_its_output(path: Path) -> None:
    mod = load(path.stem)
    doc = mod.__doc__ or ""
    assert "Expected output" in doc and "PLACEHOLDER" not in doc, path.name
    assert hasattr(mod, "Config") and hasattr(mod, "main"), path.name


def test_options_for_your_env() -> None:
    mod = load("options_for_your_env")
    outcomes = mod.main(mod.Config(n_start_states=3, horizon=60))
    assert len(outcomes) == 4
    assert outcomes[-1]  # the energy-pumping option policy reaches the flag from the valley


def _check_ivf_report(out: dict[str, float]) -> None:
    assert 0.0 <= out["success"] <= 1.0 and 0.0 <= out["mae"] <= 1.0


def test_ivf_callback_four_rooms() -> None:
    mod = load("ivf_callback_four_rooms")
    _check_ivf_report(mod.main(mod.Config(steps=600, learning_starts=200)))


def test_ivf_callback_point_mass() -> None:
    mod = load("ivf_callback_point_mass")
    _check_ivf_report(mod.main(mod.Config(steps=300, learning_starts=100)))


def test_weighted_vs_binary_four_rooms() -> None:
    mod = load("weighted_vs_binary_four_rooms")
    out = mod.main(mod.Config(steps=600, learning_starts=200))
    assert set(out) == {"true_size", "weighted", "binary"}
    assert all(0.0 <= v <= 1.0 for v in out.values())


def test_maskable_ppo_options_mdp() -> None:
    mod = load("maskable_ppo_options_mdp")
    out = mod.main(mod.Config(steps=256, eval_episodes=5))
    assert out["trained"] > 0  # the exact initiation sets always leave a way to the task


def test_dqn_montezuma() -> None:
    mod = load("dqn_montezuma")
    cfg = mod.Config(steps=120, horizon=20, learning_starts=60, buffer_size=300, n_eval_states=2)
    _check_ivf_report(mod.main(cfg))


def test_td3_door() -> None:
    mod = load("td3_door")
    _check_ivf_report(
        mod.main(mod.Config(steps=60, horizon=20, learning_starts=45, n_eval_states=2))
    )


def test_td3_her_ivf_ant_maze() -> None:
    mod = load("td3_her_ivf_ant_maze")
    _check_ivf_report(
        mod.main(mod.Config(steps=60, horizon=20, learning_starts=45, n_eval_states=2))
    )


def test_accuracy_experiment(tmp_path) -> None:
    mod = load("accuracy_experiment")
    table = mod.main(
        mod.Config(
            methods=["random", "binary"],
            episodes=1,
            out=str(tmp_path),
            overrides={"env_kwargs": {"horizon": 5}, "start_state_stride": 13},
        )
    )
    assert "binary" in table and (tmp_path / "compare" / "compare_accuracy.png").exists()
