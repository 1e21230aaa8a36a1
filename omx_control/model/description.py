"""Serial revolute chains read from URDF: the constant part of a robot model (Pinocchio's `Model`).

`read_chain` walks a URDF from its root to the end-effector link through the listed revolute joints, folds
every fixed joint into its neighbours (fixed links' inertials are merged into the moving link they hang on,
fixed offsets before a joint go into that joint's placement) and returns a `Chain`: packed float64 arrays
that the numba kernels of `dynamics.py` read directly.

Conventions (SI): lengths m, masses kg, inertias kg·m² about the link's COM in the link frame.
Link i is the body moved by joint i (0-based). Joint i's frame, at q_i = 0, sits at `joint_xyz[i]`,
rotated by `joint_rot[i]`, in the frame of link i-1 (link -1 = the world). The joint turns about the unit
vector `axis[i]` of its own frame; the link frame is the joint frame rotated by q_i about that axis.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class Chain:
    """Packed description of an n-joint serial revolute chain (arrays are read-only)."""

    joint_names: tuple[str, ...]
    joint_xyz: np.ndarray   # (n, 3) joint origin in the parent link frame, m
    joint_rot: np.ndarray   # (n, 3, 3) joint frame orientation in the parent link frame
    axis: np.ndarray        # (n, 3) unit joint axis in the joint frame
    mass: np.ndarray        # (n,) kg, link i including every fixed body hanging on it
    com: np.ndarray         # (n, 3) COM in the link frame, m
    inertia: np.ndarray     # (n, 3, 3) about the COM, link frame, kg·m²
    ee_xyz: np.ndarray      # (3,) end-effector origin in the last link's frame, m
    ee_rot: np.ndarray      # (3, 3) end-effector orientation in the last link's frame
    lower: np.ndarray       # (n,) URDF limits, rad
    upper: np.ndarray
    velocity: np.ndarray    # (n,) rad/s
    joint_kind: np.ndarray  # (n,) int64 flags for the kernels (dynamics.AXIS_GENERAL, JOINT_NEGATIVE, JOINT_ROTATED)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def with_point_mass(self, mass_kg: float, xyz_in_ee: np.ndarray | None = None) -> "Chain":
        """A copy with a point mass (kg) at the end effector (or at `xyz_in_ee`, m, in the EE frame), merged into
        the last link: the payload of the driver and the 1 kg end load of seed 002 §4."""
        if not (math.isfinite(mass_kg) and mass_kg >= 0.0):
            raise ConfigError(f"payload must be a finite mass >= 0 kg, got {mass_kg}")
        if mass_kg == 0.0:
            return self
        offset = np.zeros(3) if xyz_in_ee is None else np.asarray(xyz_in_ee, dtype=float)
        where = self.ee_xyz + self.ee_rot @ offset
        m, c, inertia = _merge_bodies(self.mass[-1], self.com[-1], self.inertia[-1], mass_kg, where, np.zeros((3, 3)))
        mass, com, inertias = self.mass.copy(), self.com.copy(), self.inertia.copy()
        mass[-1], com[-1], inertias[-1] = m, c, inertia
        return _frozen(replace(self, mass=mass, com=com, inertia=inertias))


def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw → rotation matrix Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _floats(text: str | None, count: int, what: str) -> list[float]:
    values = (text or " ".join(["0"] * count)).split()
    if len(values) != count:
        raise ConfigError(f"{what}: expected {count} numbers, got {text!r}")
    try:
        return [float(v) for v in values]
    except ValueError as exc:
        raise ConfigError(f"{what}: not a number in {text!r}") from exc


def _origin(element, what):
    origin = element.find("origin")
    if origin is None:
        return np.zeros(3), np.eye(3)
    return (np.array(_floats(origin.get("xyz"), 3, f"{what} origin xyz")),
            rpy_matrix(_floats(origin.get("rpy"), 3, f"{what} origin rpy")))


def _inertial(link):
    """(mass, com, inertia about COM) of a URDF <link> in its own frame; a link without <inertial> is massless."""
    name = link.get("name")
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    xyz, rot = _origin(inertial, f"link {name} inertial")
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        raise ConfigError(f"link {name}: <inertial> needs <mass> and <inertia>")
    mass = float(mass_el.get("value"))
    if not mass >= 0.0:
        raise ConfigError(f"link {name}: mass must be >= 0 kg, got {mass}")
    i = {k: float(inertia_el.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    local = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    return mass, xyz, rot @ local @ rot.T


def _merge_bodies(m1, c1, i1, m2, c2, i2):
    """Two rigid bodies (mass kg, COM m, inertia about own COM kg·m², one frame) → one (parallel-axis theorem)."""
    m = m1 + m2
    if m == 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    c = (m1 * c1 + m2 * c2) / m

    def shift(mass, d):
        return mass * (float(d @ d) * np.eye(3) - np.outer(d, d))

    return m, c, i1 + shift(m1, c1 - c) + i2 + shift(m2, c2 - c)


def _frozen(chain: Chain) -> Chain:
    for value in vars(chain).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return chain


def read_chain(urdf_path: Path, joint_names: list[str], end_effector: str) -> Chain:
    """Parse `urdf_path` and build the chain root → `end_effector` through the revolute `joint_names`.

    Raises ConfigError naming the problem (missing file, joint not in the URDF, joints not a serial chain, a
    non-revolute moving joint, an end-effector link not below the last joint).
    """
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"cannot read URDF {path}: {exc}") from exc
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {joint.get("name"): joint for joint in root.findall("joint")}
    child_joint = {j.find("child").get("link"): j for j in joints.values()}
    children: dict[str, list] = {}
    for j in joints.values():
        children.setdefault(j.find("parent").get("link"), []).append(j)

    for name in joint_names:
        if name not in joints:
            raise ConfigError(f"{path.name}: joint {name!r} not found (has {sorted(joints)})")
        if joints[name].get("type") not in ("revolute", "continuous"):
            raise ConfigError(f"{path.name}: joint {name!r} is {joints[name].get('type')}, expected revolute")
    if end_effector not in links:
        raise ConfigError(f"{path.name}: end-effector link {end_effector!r} not found")

    # Walk up from the end effector: every joint on the way must be fixed or one of ours, in order.
    path_joints = []
    link = end_effector
    while link in child_joint:
        j = child_joint[link]
        path_joints.append(j)
        link = j.find("parent").get("link")
    path_joints.reverse()
    moving = [j.get("name") for j in path_joints if j.get("type") != "fixed"]
    if moving != list(joint_names):
        raise ConfigError(f"{path.name}: the joints from the root to {end_effector!r} are {moving}, "
                          f"expected exactly {list(joint_names)} in that order")

    n = len(joint_names)
    joint_xyz, joint_rot, axis = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros((n, 3))
    lower, upper, velocity = np.zeros(n), np.zeros(n), np.zeros(n)
    # Placement of the current frame in the current moving link's frame (world before joint 0).
    acc_xyz, acc_rot = np.zeros(3), np.eye(3)
    k = -1
    on_path = set()
    for j in path_joints:
        xyz, rot = _origin(j, f"joint {j.get('name')}")
        place_xyz, place_rot = acc_xyz + acc_rot @ xyz, acc_rot @ rot
        on_path.add(j.find("child").get("link"))
        if j.get("type") == "fixed":
            acc_xyz, acc_rot = place_xyz, place_rot
            continue
        k += 1
        joint_xyz[k], joint_rot[k] = place_xyz, place_rot
        a = np.array(_floats(j.find("axis").get("xyz") if j.find("axis") is not None else "1 0 0", 3,
                             f"joint {j.get('name')} axis"))
        if not np.linalg.norm(a) > 0:
            raise ConfigError(f"joint {j.get('name')}: zero axis")
        axis[k] = a / np.linalg.norm(a)
        limit = j.find("limit")
        if j.get("type") == "continuous" or limit is None:
            lower[k], upper[k], velocity[k] = -math.inf, math.inf, math.inf
        else:
            lower[k], upper[k] = float(limit.get("lower", -math.inf)), float(limit.get("upper", math.inf))
            velocity[k] = float(limit.get("velocity", math.inf))
        acc_xyz, acc_rot = np.zeros(3), np.eye(3)
    ee_xyz, ee_rot = acc_xyz, acc_rot

    # Inertia of each moving link: its own URDF link plus every body attached to it by fixed joints
    # (e.g. the gripper fingers on link5), expressed in the moving link's frame.
    mass, com, inertia = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for k, name in enumerate(joint_names):
        body = joints[name].find("child").get("link")
        m, c, i = _inertial(links[body])
        stack = [(fj, np.zeros(3), np.eye(3)) for fj in children.get(body, []) if fj.get("type") == "fixed"]
        while stack:
            fj, base_xyz, base_rot = stack.pop()
            xyz, rot = _origin(fj, f"joint {fj.get('name')}")
            frame_xyz, frame_rot = base_xyz + base_rot @ xyz, base_rot @ rot
            sub = fj.find("child").get("link")
            sm, sc, si = _inertial(links[sub])
            m, c, i = _merge_bodies(m, c, i, sm, frame_xyz + frame_rot @ sc, frame_rot @ si @ frame_rot.T)
            stack += [(g, frame_xyz, frame_rot) for g in children.get(sub, []) if g.get("type") == "fixed"]
        for fj in children.get(body, []):
            if fj.get("type") != "fixed" and fj.find("child").get("link") not in on_path:
                raise ConfigError(f"{path.name}: moving joint {fj.get('name')!r} branches off {body!r}; "
                                  "only serial chains are supported")
        mass[k], com[k], inertia[k] = m, c, i
    return _frozen(Chain(tuple(joint_names), joint_xyz, joint_rot, axis, mass, com, inertia, ee_xyz, ee_rot,
                         lower, upper, velocity, _joint_kinds(axis, joint_rot)))


def _joint_kinds(axis, joint_rot) -> np.ndarray:
    """Flags that let the kernels skip work: coordinate axes (±x, ±y, ±z) and unrotated joint frames."""
    from .dynamics import AXIS_GENERAL, JOINT_NEGATIVE, JOINT_ROTATED

    kinds = np.zeros(len(axis), dtype=np.int64)
    for i, (a, rot) in enumerate(zip(axis, joint_rot)):
        code = AXIS_GENERAL
        for k in range(3):
            if abs(abs(a[k]) - 1.0) < 1e-15 and np.all(np.delete(a, k) == 0.0):
                code = k | (JOINT_NEGATIVE if a[k] < 0 else 0)
        kinds[i] = code | (0 if np.array_equal(rot, np.eye(3)) else JOINT_ROTATED)
    return kinds
