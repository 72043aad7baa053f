"""Every example runs end to end on a tiny budget."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

EXAMPLES = Path(__file__).parents[1] / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(mod)
    return mod


def test_options_for_your_env() -> None:
    mod = load("options_for_your_env")
    outcomes = mod.main(mod.Config(n_start_states=3, horizon=60))
    assert len(outcomes) == 4
    assert outcomes[-1]  # the energy-pumping option policy reaches the flag from the valley


def test_ivf_callback_four_rooms() -> None:
    mod = load("ivf_callback_four_rooms")
    admitted = mod.main(mod.Config(steps=600, learning_starts=200))
    assert set(admitted) == {"top_left", "top_right", "bottom_left", "bottom_right"}
    assert all(0.0 <= v <= 1.0 for v in admitted.values())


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
