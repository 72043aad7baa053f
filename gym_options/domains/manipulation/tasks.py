"""robosuite task classes behind the InitSet manipulation domains.

- :class:`DoorTask`: robosuite's ``Door`` (fixed handle, no latch) with the door at one fixed
  pose, so start states stored as joint configurations stay valid across resets.
- :class:`LeverTask`, :class:`SlideTask`: our own tasks written like ``Door`` on a 0.8 x 0.8 m
  table, with the articulated objects of :mod:`.objects` at a fixed pose.

Every task adds a MuJoCo ``touch`` sensor on each Panda finger pad (robosuite's Panda gripper
only has a wrist force/torque sensor) and exposes the same names: ``object_joint``,
``handle_geom``, ``handle_site``, ``moving_body`` and ``joint_goal`` (success when the object
joint reaches it). Import this module only when robosuite is installed.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
from robosuite.environments.manipulation.door import Door
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import array_to_string, find_elements
from robosuite.utils.observables import Observable, sensor
from robosuite.utils.placement_samplers import UniformRandomSampler

from gym_options.domains.manipulation.objects import LeverObject, SlideObject

__all__ = ["DoorTask", "LeverTask", "SlideTask", "TOUCH_SENSORS", "add_touch_sensors"]

#: names of the two finger-pad touch sensors (left pad = finger_joint1, right = finger_joint2).
TOUCH_SENSORS = ("initset_touch_left", "initset_touch_right")
#: (finger tip body suffix, pad centre in that body) for the Panda gripper's two pads.
_PADS = (("finger_joint1_tip", "0 -0.005 -0.015"), ("finger_joint2_tip", "0 0.005 -0.015"))
#: robosuite's Door draws its rotation from (-pi/2 - 0.25, -pi/2); we fix it at the middle.
DOOR_ROTATION = -np.pi / 2.0 - 0.125


def add_touch_sensors(env: ManipulationEnv) -> None:
    """Add a touch site (the pad's box, 1-2 mm larger) and a touch sensor on each finger pad."""
    prefix = env.robots[0].gripper["right"].naming_prefix
    for (body, pos), name in zip(_PADS, TOUCH_SENSORS):
        el = find_elements(
            root=env.model.worldbody,
            tags="body",
            attribs={"name": prefix + body},
            return_first=True,
        )
        if el is None:  # pragma: no cover - only with a non-Panda gripper
            raise ValueError(f"finger pad body {prefix + body!r} not found; use the Panda gripper")
        ET.SubElement(
            el, "site", name=name, type="box", pos=pos, size="0.0095 0.0055 0.0095", rgba="0 0 0 0"
        )
        ET.SubElement(env.model.sensor, "touch", name=name, site=name)


class _Handles:
    """Shared references: object joint, moving body and handle; success at ``joint_goal``."""

    joint_goal: float
    object_joint: str
    handle_geom: str
    handle_site: str
    moving_body: str

    def _setup_handle_references(self) -> None:
        sim = self.sim
        self.object_qpos_addr = sim.model.get_joint_qpos_addr(self.object_joint)
        self.object_qvel_addr = sim.model.get_joint_qvel_addr(self.object_joint)
        self.handle_site_id = sim.model.site_name2id(self.handle_site)
        self.handle_geom_id = sim.model.geom_name2id(self.handle_geom)
        self.moving_body_id = sim.model.body_name2id(self.moving_body)

    @property
    def object_joint_pos(self) -> float:
        return float(self.sim.data.qpos[self.object_qpos_addr])

    def _check_success(self) -> bool:
        return self.object_joint_pos >= self.joint_goal

    def _handle_observables(self, observables: dict[str, Any]) -> dict[str, Any]:
        @sensor(modality="object")
        def handle_pos(obs_cache: dict) -> np.ndarray:
            return np.array(self.sim.data.site_xpos[self.handle_site_id])

        @sensor(modality="object")
        def object_joint_qpos(obs_cache: dict) -> np.ndarray:
            return np.array([self.sim.data.qpos[self.object_qpos_addr]])

        for s in (handle_pos, object_joint_qpos):
            observables[s.__name__] = Observable(
                name=s.__name__, sensor=s, sampling_rate=self.control_freq
            )
        return observables


class DoorTask(_Handles, Door):
    """robosuite ``Door`` without the latch, at a fixed pose, with finger-pad touch sensors.

    Success when the hinge reaches ``joint_goal`` = 0.3 rad (robosuite's own threshold).
    """

    joint_goal = 0.3

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault("use_latch", False)
        if kwargs["use_latch"]:
            raise ValueError("DoorTask uses the door without a latch (1-DoF); got use_latch=True")
        kwargs["placement_initializer"] = UniformRandomSampler(
            name="ObjectSampler",
            x_range=[0.08, 0.08],
            y_range=[0.0, 0.0],
            rotation=DOOR_ROTATION,
            rotation_axis="z",
            ensure_object_boundary_in_range=False,
            ensure_valid_placement=False,
            reference_pos=(-0.2, -0.35, 0.8),
        )
        super().__init__(**kwargs)

    def _load_model(self) -> None:
        super()._load_model()
        self.object_joint = self.door.hinge_joint
        self.handle_geom = self.door.naming_prefix + "handle"
        self.handle_site = self.door.important_sites["handle"]
        self.moving_body = self.door.door_body
        add_touch_sensors(self)

    def _setup_references(self) -> None:
        super()._setup_references()
        self._setup_handle_references()


class _ArticulatedTask(_Handles, ManipulationEnv):
    """A 1-DoF articulated object welded to a 0.8 x 0.8 m table in front of one robot arm."""

    object_cls: type = LeverObject
    object_name: str = ""
    #: object base position relative to the table top centre.
    object_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __init__(self, robots: Any = "Panda", **kwargs: Any) -> None:
        self.table_full_size = (0.8, 0.8, 0.05)
        self.table_offset = np.array((0.0, 0.0, 0.8))
        kwargs.pop("use_object_obs", None)
        super().__init__(robots=robots, **kwargs)

    def reward(self, action: Any = None) -> float:
        return 1.0 if self._check_success() else 0.0

    def _load_model(self) -> None:
        super()._load_model()
        robot_model = self.robots[0].robot_model
        robot_model.set_base_xpos(robot_model.base_xpos_offset["table"](self.table_full_size[0]))
        arena = TableArena(table_full_size=self.table_full_size, table_offset=self.table_offset)
        arena.set_origin([0, 0, 0])
        self.articulated = self.object_cls(name=self.object_name)
        pos = self.table_offset + np.asarray(self.object_offset)
        self.articulated.get_obj().set("pos", array_to_string(pos))
        self.model = ManipulationTask(
            mujoco_arena=arena,
            mujoco_robots=[r.robot_model for r in self.robots],
            mujoco_objects=self.articulated,
        )
        self.object_joint = self.articulated.joint_name
        self.handle_geom = self.articulated.handle_geom
        self.handle_site = self.articulated.important_sites["handle"]
        self.moving_body = self.articulated.moving_body
        add_touch_sensors(self)

    def _setup_references(self) -> None:
        super()._setup_references()
        self._setup_handle_references()

    def _setup_observables(self) -> dict[str, Any]:
        return self._handle_observables(super()._setup_observables())


class LeverTask(_ArticulatedTask):
    """Flip a crank lever from q = 0 to ``joint_goal`` = 1.0 rad (hinge range 0..1.2)."""

    object_cls = LeverObject
    object_name = "Lever"
    object_offset = (0.05, -0.2, 0.0)
    joint_goal = 1.0


class SlideTask(_ArticulatedTask):
    """Slide a bar knob along its rail from q = 0 to ``joint_goal`` = 0.12 m (range 0..0.16)."""

    object_cls = SlideObject
    object_name = "Slide"
    object_offset = (0.0, 0.0, 0.0)
    joint_goal = 0.12
