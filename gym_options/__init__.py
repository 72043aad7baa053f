"""gym_options: turn Gymnasium envs into options-MDPs with resettable start states.

``import gym_options`` registers the InitSet-* envs; it needs only gymnasium and numpy (each
domain imports its simulator when made).

Example:
    >>> import gymnasium as gym, gym_options
    >>> env = gym.make("InitSet-FourRooms-Symbolic-v0")
    >>> [o.name for o in env.unwrapped.options]
    ['top_left', 'top_right', 'bottom_left', 'bottom_right']
"""

from __future__ import annotations

from gymnasium.envs.registration import WrapperSpec, register, registry

from gym_options.domain import OptionsDomain, OptionsEnv, find_domain
from gym_options.errors import Error
from gym_options.options import Option
from gym_options.snapshots.base import Snapshot, SnapshotBackend
from gym_options.task_episode import OptionRollout, TaskEpisode
from gym_options.wrappers import (
    FixedSampler,
    OptionExecution,
    OptionsMDP,
    RoundRobinSampler,
    TaskSampler,
    UniformSampler,
)

__version__ = "0.1.0"

__all__ = [
    "Error",
    "Option",
    "OptionsDomain",
    "OptionsEnv",
    "find_domain",
    "Snapshot",
    "SnapshotBackend",
    "TaskEpisode",
    "OptionRollout",
    "OptionExecution",
    "OptionsMDP",
    "TaskSampler",
    "RoundRobinSampler",
    "UniformSampler",
    "FixedSampler",
    "make",
    "ENV_IDS",
]

_VIEW = WrapperSpec("OptionExecution", "gym_options.wrappers.option_execution:OptionExecution", {})
#: the mazes' view reports the paper's -1 / 0 task reward (HER relabels with the same convention).
_NEGATIVE_VIEW = WrapperSpec(
    "OptionExecution",
    "gym_options.wrappers.option_execution:OptionExecution",
    {"reward_type": "negative"},
)

#: id -> (entry point, kwargs)
_ENVS: dict[str, tuple[str, dict]] = {
    "InitSet-FourRooms-v0": ("gym_options.domains.four_rooms:FourRoomsEnv", {}),
    "InitSet-FourRooms-Symbolic-v0": (
        "gym_options.domains.four_rooms:FourRoomsEnv",
        {"obs_type": "symbolic"},
    ),
    "InitSet-MontezumaRevenge-v0": ("gym_options.domains.montezuma:MontezumaRevengeEnv", {}),
    "InitSet-AntMediumMaze-v0": ("gym_options.domains.ant_maze:AntMediumMazeEnv", {}),
    "InitSet-AntMediumMaze-Eval-v0": (
        "gym_options.domains.ant_maze:AntMediumMazeEnv",
        {"eval_mode": True},
    ),
    "InitSet-PointMediumMaze-v0": ("gym_options.domains.point_maze:PointMediumMazeEnv", {}),
    "InitSet-PointMediumMaze-Eval-v0": (
        "gym_options.domains.point_maze:PointMediumMazeEnv",
        {"eval_mode": True},
    ),
    "InitSet-Door-v0": ("gym_options.domains.manipulation:DoorEnv", {}),
    "InitSet-Lever-v0": ("gym_options.domains.manipulation:LeverEnv", {}),
    "InitSet-Slide-v0": ("gym_options.domains.manipulation:SlideEnv", {}),
}

ENV_IDS: tuple[str, ...] = tuple(_ENVS)

for _id, (_entry, _kwargs) in _ENVS.items():
    if _id not in registry:
        _view = _NEGATIVE_VIEW if "MediumMaze" in _id else _VIEW
        register(_id, entry_point=_entry, kwargs=_kwargs, additional_wrappers=(_view,))


def make(env_id: str, **kwargs):  # noqa: ANN201 - returns gym.Env
    """``gym.make`` for InitSet ids, with close-match suggestions for a mistyped id."""
    import gymnasium as gym

    from gym_options.errors import suggest

    if env_id not in registry:
        raise ValueError(
            f"Unknown env id {env_id!r}.{suggest(env_id, ENV_IDS) or ' Known: ' + ', '.join(ENV_IDS)}"
        )
    return gym.make(env_id, **kwargs)
