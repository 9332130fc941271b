"""Robot kinematic models (task maps from joint space to the points RMPflow controls)."""

from rmpcli.robots.panda import PandaModel, panda_urdf_path

__all__ = ["PandaModel", "panda_urdf_path"]
