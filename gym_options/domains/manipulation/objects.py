"""Articulated MJCF objects for the Lever and Slide tasks, in the style of robosuite's DoorObject.

- :class:`LeverObject`: a crank lever on a horizontal hinge (``assets/manipulation/lever.xml``).
- :class:`SlideObject`: a bar knob on a carriage that slides along a rail (``slide.xml``).

Both are ``robosuite.models.objects.MujocoXMLObject`` subclasses (import this module only when
robosuite is installed); each names its moving body, its 1-DoF joint and its handle geom/site.
"""

from __future__ import annotations

from importlib import resources

from robosuite.models.objects import MujocoXMLObject

__all__ = ["LeverObject", "SlideObject", "asset_path"]


def asset_path(name: str) -> str:
    """Absolute path of an MJCF file shipped in ``gym_options/assets/manipulation/``."""
    return str(resources.files("gym_options") / "assets" / "manipulation" / name)


class _ArticulatedObject(MujocoXMLObject):
    """A fixed-base object with one joint, one moving body and one handle (geom + site)."""

    xml_file: str = ""
    moving: str = ""
    joint: str = ""

    def __init__(self, name: str) -> None:
        super().__init__(
            asset_path(self.xml_file),
            name=name,
            joints=None,  # keep the joint written in the XML; the base is welded to the table
            obj_type="all",
            duplicate_collision_geoms=True,
        )
        self.moving_body = self.naming_prefix + self.moving
        self.joint_name = self.naming_prefix + self.joint
        self.handle_geom = self.naming_prefix + "handle"

    @property
    def important_sites(self) -> dict[str, str]:
        dic = super().important_sites
        dic.update({"handle": self.naming_prefix + "handle"})
        return dic


class LeverObject(_ArticulatedObject):
    """Crank lever: hinge ``hinge`` (range 0..1.2 rad), moving body ``lever``, handle bar."""

    xml_file = "lever.xml"
    moving = "lever"
    joint = "hinge"


class SlideObject(_ArticulatedObject):
    """Sliding knob: slide joint ``slide`` (range 0..0.16 m), moving body ``slider``, bar knob."""

    xml_file = "slide.xml"
    moving = "slider"
    joint = "slide"
