"""The two views of an options domain.

- :class:`OptionExecution`: one episode = one option rollout (for training option policies).
- :class:`OptionsMDP`: action = option, with ``initiation_mask()`` (for policies over options).
- Samplers choosing the option and start state of each option-execution episode.
"""

from gym_options.wrappers.option_execution import OptionExecution
from gym_options.wrappers.options_mdp import OptionsMDP
from gym_options.wrappers.samplers import (
    FixedSampler,
    RoundRobinSampler,
    TaskSampler,
    UniformSampler,
    make_sampler,
)

__all__ = [
    "OptionExecution",
    "OptionsMDP",
    "TaskSampler",
    "RoundRobinSampler",
    "UniformSampler",
    "FixedSampler",
    "make_sampler",
]
