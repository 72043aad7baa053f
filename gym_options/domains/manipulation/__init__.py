"""InitSet manipulation domains on robosuite: Door, Lever and Slide (paper Appendix A, B.2).

- :class:`DoorEnv` (``InitSet-Door-v0``), :class:`LeverEnv` (``InitSet-Lever-v0``),
  :class:`SlideEnv` (``InitSet-Slide-v0``): see :mod:`.base` for the spaces, reward and
  termination.
- :mod:`.tasks`: the robosuite task classes; :mod:`.objects`: the lever and slider MJCF objects;
  :mod:`.grasps` and :mod:`.ik`: how the 250 start states per task are generated.

Importing this package needs only gymnasium and numpy; robosuite is imported when an env is made.
"""

from gym_options.domains.manipulation.base import (
    ACTION_LAYOUT,
    OBS_LAYOUT,
    TASKS,
    DoorEnv,
    LeverEnv,
    ManipulationDomain,
    SlideEnv,
    scripted_action,
)

__all__ = [
    "DoorEnv",
    "LeverEnv",
    "SlideEnv",
    "ManipulationDomain",
    "TASKS",
    "OBS_LAYOUT",
    "ACTION_LAYOUT",
    "scripted_action",
]
