"""The Panda's identified dynamic parameters (Gaz et al., IEEE RA-L 2019), for the dynamics simulation
(``simulate.mode=dynamics``): :func:`dynamics_urdf`.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

import numpy as np

#: N·m, per arm joint (Franka datasheet)
TORQUE_LIMIT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])

#: link name -> (mass kg, centre of mass (3,) m, inertia (ixx, iyy, izz, ixy, ixz, iyz) kg·m²)
INERTIALS: dict[str, tuple[float, tuple[float, float, float], tuple[float, ...]]] = {
    "panda_link0": (0.629769, (-0.041018, -0.00014, 0.049974), (0.00315, 0.00388, 0.004285, 8.2904e-07, 0.00015,
                                                               8.2299e-06)),
    "panda_link1": (4.970684, (0.003875, 0.002081, -0.04762), (0.70337, 0.70661, 0.009117, -0.000139, 0.006772,
                                                              0.019169)),
    "panda_link2": (0.646926, (-0.003141, -0.02872, 0.003495), (0.007962, 0.02811, 0.025995, -0.003925, 0.010254,
                                                               0.000704)),
    "panda_link3": (3.228604, (0.027518, 0.039252, -0.066502), (0.037242, 0.036155, 0.01083, -0.004761, -0.011396,
                                                               -0.012805)),
    "panda_link4": (3.587895, (-0.05317, 0.104419, 0.027454), (0.025853, 0.019552, 0.028323, 0.007796, -0.001332,
                                                              0.008641)),
    "panda_link5": (1.225946, (-0.011953, 0.041065, -0.038437), (0.035549, 0.029474, 0.008627, -0.002117, -0.004037,
                                                                0.000229)),
    "panda_link6": (1.666555, (0.060149, -0.014117, -0.010517), (0.001964, 0.004354, 0.005433, 0.000109, -0.001158,
                                                                0.000341)),
    "panda_link7": (0.735522, (0.010517, -0.004252, 0.061597), (0.012516, 0.010027, 0.004815, -0.000428, -0.001196,
                                                               -0.000741)),
    "panda_hand": (0.73, (-0.01, 0.0, 0.03), (0.001, 0.0025, 0.0017, 0.0, 0.0, 0.0)),
    "panda_leftfinger": (0.015, (0.0, 0.0, 0.0), (2.375e-06, 2.375e-06, 7.5e-07, 0.0, 0.0, 0.0)),
    "panda_rightfinger": (0.015, (0.0, 0.0, 0.0), (2.375e-06, 2.375e-06, 7.5e-07, 0.0, 0.0, 0.0)),
}


def _inertial_xml(mass: float, com: tuple[float, float, float], inertia: tuple[float, ...]) -> str:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    return (f'<inertial><origin xyz="{com[0]} {com[1]} {com[2]}" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial>')


def with_identified_inertials(urdf_text: str, mesh_root: Path) -> str:
    """The URDF text with every link of :data:`INERTIALS` given its identified inertial, links
    without one (massless frames) left as they are, and relative mesh file names made absolute
    under ``mesh_root``. Raises ValueError when a link of the table is missing.

    pybullet_data's ``franka_panda/panda.urdf`` carries placeholder inertias (every link: a 0.1 kg·m²
    diagonal at the link origin). A torque-controlled simulation needs the real ones: :data:`INERTIALS` are
    the masses (kg), centres of mass (m, in each link's URDF frame) and inertia tensors (kg·m², about the
    centre of mass, link axes) identified by Gaz, Cognetti, Oliva, Robuffo Giordano and De Luca,
    "Dynamic Identification of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
    Penalty-Based Optimization", IEEE RA-L 2019 — the values Franka's own ROS description ships
    (franka_description, ``inertial.yaml``). The hand and fingers are the description's nominal values."""
    out = urdf_text
    for link, (mass, com, inertia) in INERTIALS.items():
        pattern = re.compile(rf'(<link name="{link}">)(.*?)(</link>)', re.S)
        m = pattern.search(out)
        if m is None:
            raise ValueError(f"the URDF has no link {link!r}")
        body = re.sub(r"<inertial>.*?</inertial>", "", m.group(2), flags=re.S)
        out = out[: m.start()] + m.group(1) + _inertial_xml(mass, com, inertia) + body + m.group(3) + out[m.end():]

    def absolute(mm: re.Match) -> str:
        name = mm.group(1).removeprefix("package://")
        return mm.group(0) if name.startswith("/") else f'filename="{mesh_root / name}"'

    return re.sub(r'filename="([^"]+)"', absolute, out)


def dynamics_urdf(urdf: str | Path) -> Path:
    """A copy of the Panda URDF ``urdf`` with the identified inertials (:func:`with_identified_inertials`) and
    absolute mesh paths, in a per-user cache folder (rewritten only when its content changes). Returns its path.

    The kinematics (joint origins, axes, limits) are unchanged. Torque limits (:data:`TORQUE_LIMIT`) are the
    datasheet's: 87 N·m for joints 1-4, 12 N·m for joints 5-7."""
    src = Path(urdf)
    text = with_identified_inertials(src.read_text(), src.parent)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = Path(os.environ.get("RMP_CACHE_DIR", Path.home() / ".cache" / "rmpcli")) / "urdf"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        folder = Path(tempfile.gettempdir()) / "rmpcli-urdf"
        folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"panda_identified_{digest}.urdf"
    if not path.is_file():
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        tmp.replace(path)
    return path
