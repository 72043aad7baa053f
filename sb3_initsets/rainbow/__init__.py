"""Rainbow DQN for Stable-Baselines3 (prioritized n-step replay, double-Q, dueling, C51, noisy nets).

Exports :class:`RainbowDQN`, its policies (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``)
and :func:`categorical_projection`; ``PLAIN_DQN`` holds the switches that make it plain DQN.
"""

from sb3_initsets.rainbow.policies import (
    CnnPolicy,
    MlpPolicy,
    MultiInputPolicy,
    NoisyLinear,
    RainbowNetwork,
    RainbowPolicy,
)
from sb3_initsets.rainbow.rainbow import PLAIN_DQN, RainbowDQN, categorical_projection

__all__ = [
    "CnnPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "NoisyLinear",
    "PLAIN_DQN",
    "RainbowDQN",
    "RainbowNetwork",
    "RainbowPolicy",
    "categorical_projection",
]
