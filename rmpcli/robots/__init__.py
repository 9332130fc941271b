"""Robot kinematic models (task maps from joint space to the points RMPflow controls). ``ARMS``: the arms a robot
task runs on (``robot=NAME``), all with the Panda's kinematic chain (the FR3's joint origins and axes are the
Panda's; their limits differ: ``conf/robot/*.yaml``).
"""

from rmpcli.robots.panda import ARMS, PandaModel, is_arm, panda_urdf_path

__all__ = ["ARMS", "PandaModel", "is_arm", "panda_urdf_path"]
