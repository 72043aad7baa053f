"""sb3_initsets: initiation-set learners, SB3 glue, RainbowDQN, skill chaining and experiments.

Heavy submodules (torch, stable-baselines3) load lazily on first attribute access so that
``import sb3_initsets`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

from gym_options import __version__  # the version lives in one place: gym_options/__init__.py

# public name -> module that defines it
_LAZY: dict[str, str] = {
    "IVF": "sb3_initsets.learners",
    "InitiationClassifier": "sb3_initsets.learners",
    "InitiationLearner": "sb3_initsets.learners",
    "Optimism": "sb3_initsets.learners",
    "IVFCallback": "sb3_initsets.callbacks",
    "InitiationClassifierCallback": "sb3_initsets.callbacks",
    "OptionReplayBuffer": "sb3_initsets.buffers",
    "OptionHerReplayBuffer": "sb3_initsets.buffers",
    "RainbowDQN": "sb3_initsets.rainbow",
}

__all__ = [*sorted(_LAZY), "__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_initsets' has no attribute {name!r}")
