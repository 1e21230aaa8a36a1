"""`RobotModel`: one robot (description + limits + kinematics), immutable and cheap to share, and `load_robot`.

Every method takes joint arrays with an optional leading batch axis: q of shape (n,) or (N, n).
Units: rad, rad/s, rad/s², N·m, kg·m², m. Coordinates are the robot's own joint angles (for the OM-X the ROBOTIS
URDF angles used on every topic). A robot whose paper uses other generalised coordinates than the URDF chain's
relative angles declares `chain_map` A in its YAML (chain angles = A θ, e.g. seed 002's absolute link angles);
the dynamics are then B_θ = Aᵀ B A, C_θ = Aᵀ C A, G_θ = Aᵀ G, exactly, because A is constant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from ..config import config_path
from ..errors import ConfigError
from . import dynamics as _dyn
from .description import Chain, read_chain
from .kinematics import DHKinematics, Planar2RKinematics


class _Empty(dict):
    """Empty arrays per joint count: the kernels' outputs and inputs that a call does not use (writable, so that
    every call has the same numba signature; nothing is ever written to a size-0 array)."""

    def __init__(self, shape, dtype=np.float64):
        super().__init__()
        self._shape, self._dtype = shape, dtype

    def __missing__(self, n):
        arr = np.empty(tuple(n if s is None else s for s in self._shape), dtype=self._dtype)
        self[n] = arr
        return arr


_NO_TAU = _Empty((0, None))
_NO_FREE = _Empty((0, None), np.bool_)
_NO_MATRIX = _Empty((0, None, None))


def _lanes(num):
    """The kernels' lane marker for a batch of num configurations (dynamics.ONE_LANE: compact code for one)."""
    return _dyn.ONE_LANE if num == 1 else _dyn.lane_marker(num)


def _as_batch(x, n, what):
    """x (n,) or (N, n) -> (a C-contiguous, writable (N, n) float64 array, single). Read-only input (a view of
    message bytes, a reference the schedule hands out) is copied: numba compiles (or loads from its cache, ~5-15 ms)
    one specialisation per read-only flag, so the kernels see one array type and a warm-up covers every call."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape[-1:] != (n,) or arr.ndim not in (1, 2):
        raise ValueError(f"{what} must have shape ({n},) or (N, {n}), got {arr.shape}")
    if not arr.flags.writeable:
        arr = arr.copy()
    if arr.ndim == 1:
        return np.ascontiguousarray(arr)[None], True
    return np.ascontiguousarray(arr), False


@dataclass(frozen=True)
class RobotModel:
    """A serial revolute robot: the `Chain` of its URDF plus the data of its YAML (limits, gravity, kinematics)."""

    name: str
    chain: Chain
    joint_names: tuple[str, ...]
    lower: np.ndarray            # (n,) rad
    upper: np.ndarray            # (n,) rad
    velocity_limit: np.ndarray   # (n,) rad/s
    torque_limit: np.ndarray     # (n,) N·m
    gravity_vector: np.ndarray   # (3,) m/s²
    kinematics: object           # DHKinematics | Planar2RKinematics | None
    chain_map: np.ndarray | None = None   # (n, n): chain angles = chain_map @ q
    urdf_path: Path | None = None
    payload_kg: float = 0.0
    description: str = ""
    _inv_map: np.ndarray | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    # ----- coordinates -------------------------------------------------------------------------------------------
    def to_chain(self, q):
        """Robot coordinates (..., n) → URDF chain angles (identity unless `chain_map`)."""
        q = np.asarray(q, dtype=np.float64)
        return q if self.chain_map is None else q @ self.chain_map.T

    def from_chain(self, q_chain):
        q_chain = np.asarray(q_chain, dtype=np.float64)
        return q_chain if self.chain_map is None else q_chain @ self._inv_map.T

    def _args(self):
        c = self.chain
        return c.joint_kind, c.joint_xyz, c.joint_rot, c.axis, c.mass, c.com, c.inertia

    def _congruent(self, m):
        """Aᵀ M A for (N, n, n)."""
        a = self.chain_map
        return m if a is None else np.einsum("ki,nkl,lj->nij", a, m, a)

    def _cotransform(self, v):
        """Aᵀ v for (N, n) generalised forces."""
        return v if self.chain_map is None else v @ self.chain_map

    # ----- dynamics, seed 000 eq. (44) ----------------------------------------------------------------------------
    def _evaluate(self, what, q, dq=None):
        """Run the batch kernel for the WANT_* flags `what`: dict of chain-coordinate arrays, and `single`.
        Arrays not asked for are the shared size-0 ones (one config: ~3 µs here, 2 of them the kernel call)."""
        qb, single = _as_batch(q, self.n, "q")
        num, n = len(qb), self.n
        if dq is None:
            dqb = qb
        else:
            dqb, _ = _as_batch(dq, n, "dq")
            if len(dqb) != num:
                raise ValueError(f"q and dq batch sizes differ: {num} vs {len(dqb)}")
        out = {"b": np.empty((num, n, n)) if what & _dyn.WANT_B else _NO_MATRIX[n],
               "c": np.empty((num, n, n)) if what & _dyn.WANT_C else _NO_MATRIX[n],
               "g": np.empty((num, n)) if what & _dyn.WANT_G else _NO_TAU[n],
               "dg": np.empty((num, n, n)) if what & _dyn.WANT_DG else _NO_MATRIX[n]}
        if self.chain_map is not None:
            qb, dqb = self.to_chain(qb), self.to_chain(dqb)
        _dyn.evaluate_batch(what, qb, dqb, _NO_TAU[n], _NO_FREE[n], *self._args(), self.gravity_vector,
                            out["b"], out["c"], out["g"], out["dg"], _NO_TAU[n], _lanes(num))
        return out, single

    def dynamics_terms(self, q, dq):
        """(B, C, G) at once: (..., n, n), (..., n, n), (..., n). Cheaper than three separate calls."""
        out, single = self._evaluate(_dyn.WANT_B | _dyn.WANT_C | _dyn.WANT_G, q, dq)
        b, c, g = self._congruent(out["b"]), self._congruent(out["c"]), self._cotransform(out["g"])
        return (b[0], c[0], g[0]) if single else (b, c, g)

    def mass_matrix(self, q):
        """B(q), seed 000 eq. (39)/(45): (..., n, n) kg·m² (symmetric positive definite)."""
        out, single = self._evaluate(_dyn.WANT_B, q)
        b = self._congruent(out["b"])
        return b[0] if single else b

    def coriolis(self, q, dq):
        """C(q, q̇) from the Christoffel symbols, seed 000 eqs. (48)-(49): (..., n, n) N·m·s/rad."""
        out, single = self._evaluate(_dyn.WANT_C, q, dq)
        c = self._congruent(out["c"])
        return c[0] if single else c

    def gravity(self, q):
        """G(q) = (∂V/∂q)ᵀ, seed 000 eq. (47): (..., n) N·m."""
        out, single = self._evaluate(_dyn.WANT_G, q)
        g = self._cotransform(out["g"])
        return g[0] if single else g

    def gravity_jacobian(self, q):
        """∂G/∂q (..., n, n) N·m/rad (symmetric: G is a gradient; seed 001 property 2)."""
        out, single = self._evaluate(_dyn.WANT_DG, q)
        dg = self._congruent(out["dg"])
        return dg[0] if single else dg

    def inverse_dynamics(self, q, dq, ddq):
        """τ = B q̈ + C q̇ + G (seed 000 eq. 44): (..., n) N·m."""
        b, c, g = self.dynamics_terms(q, dq)
        dq, ddq = np.asarray(dq, dtype=float), np.asarray(ddq, dtype=float)
        return (b @ ddq[..., None])[..., 0] + (c @ dq[..., None])[..., 0] + g

    def forward_dynamics(self, q, dq, tau, free=None):
        """q̈ = B⁻¹(τ − C q̇ − G): (..., n) rad/s². `free` (bool, same shape) holds joints with free = False
        (q̈ = 0, reduced dynamics for the rest: a joint resting on a hard stop)."""
        qb, single = _as_batch(q, self.n, "q")
        dqb, _ = _as_batch(dq, self.n, "dq")
        taub, _ = _as_batch(tau, self.n, "tau")
        if not len(qb) == len(dqb) == len(taub):
            raise ValueError(f"q, dq and tau batch sizes differ: {len(qb)}, {len(dqb)}, {len(taub)}")
        if free is None:
            freeb = np.ones(qb.shape, dtype=np.bool_)
        else:
            freeb = np.ascontiguousarray(np.broadcast_to(np.asarray(free, dtype=np.bool_), qb.shape))
        ddq = np.empty_like(qb)
        n = self.n
        none3, none2 = _NO_MATRIX[n], _NO_TAU[n]
        if self.chain_map is not None and not freeb.all():
            # a held joint is a constraint in robot coordinates: the model's mapped kernel (the plant's too)
            _dyn.forward_dynamics_mapped_many(qb, dqb, taub, freeb, np.ascontiguousarray(self.chain_map, dtype=float),
                                              np.ascontiguousarray(self._inv_map), *self._args(),
                                              self.gravity_vector, ddq)
        elif self.chain_map is None:
            _dyn.evaluate_batch(_dyn.WANT_FD, qb, dqb, taub, freeb, *self._args(), self.gravity_vector,
                                none3, none3, none2, none3, ddq, _lanes(len(qb)))
        else:
            # τ_θ = Aᵀ τ_q  →  τ_q = A⁻ᵀ τ_θ ; θ̈ = A⁻¹ q̈
            tau_chain = np.ascontiguousarray(taub @ self._inv_map)
            _dyn.evaluate_batch(_dyn.WANT_FD, np.ascontiguousarray(self.to_chain(qb)),
                                np.ascontiguousarray(self.to_chain(dqb)), tau_chain, freeb, *self._args(),
                                self.gravity_vector, none3, none3, none2, none3, ddq, _lanes(len(qb)))
            ddq = self.from_chain(ddq)
        return ddq[0] if single else ddq

    def forward_dynamics_kernel(self):
        """(kernel, args, make_workspace) for numba code that integrates this robot: with
        ws = make_workspace(n) and scratch b (n,n), c (n,n), g (n,), call
        `kernel(q, dq, tau, free, *args, ddq, ws, b, c, g)` on one configuration (chain coordinates: see
        `chain_map`; robots without one, like the OM-X, use their own angles)."""
        return _dyn.forward_dynamics, (*self._args(), self.gravity_vector), _dyn.make_workspace

    # ----- kinematics, seed 000 §II.A -----------------------------------------------------------------------------
    def frame_placement(self, q):
        """End-effector position (..., 3) m and rotation (..., 3, 3) in the world frame, by the URDF chain."""
        qb, single = _as_batch(q, self.n, "q")
        pos, rot = np.empty((len(qb), 3)), np.empty((len(qb), 3, 3))
        c = self.chain
        _dyn.end_effector_batch(self.to_chain(qb), c.joint_kind, c.joint_xyz, c.joint_rot, c.axis, c.com, c.inertia,
                                c.ee_xyz, c.ee_rot, pos, rot)
        return (pos[0], rot[0]) if single else (pos, rot)

    def fk(self, q):
        """End-effector (position (..., 3) m in the world frame, pitch (...) rad); DESIGN §4's pitch."""
        if self.kinematics is None:
            raise ValueError(f"robot {self.name!r} has no closed-form kinematics in its YAML")
        return self.kinematics.fk(self.to_chain(q))

    def ik(self, position, pitch=None, elbow="up"):
        """Joint angles (n,) reaching `position` (m, world) with `pitch` (rad); ValueError naming why if the target
        is not finite, out of reach, or only reachable outside the joint limits."""
        if self.kinematics is None:
            raise ValueError(f"robot {self.name!r} has no closed-form kinematics in its YAML")
        if isinstance(self.kinematics, DHKinematics):
            if pitch is None:
                raise ValueError("the OM-X IK needs a pitch (rad), seed 000 eq. (9)")
            return self.kinematics.ik(position, pitch, elbow, lower=self.lower, upper=self.upper,
                                      joint_names=self.joint_names)
        q = self.from_chain(self.kinematics.ik(position, pitch, elbow))
        for i, name in enumerate(self.joint_names):
            if not self.lower[i] - 1e-9 <= q[i] <= self.upper[i] + 1e-9:
                raise ValueError(f"IK solution puts {name} at {q[i]:.4f} rad, outside its limits "
                                 f"[{self.lower[i]:.4f}, {self.upper[i]:.4f}] rad")
        return q

    def within_limits(self, q, tol=0.0) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ----- variants -----------------------------------------------------------------------------------------------
    def with_payload(self, mass_kg: float) -> "RobotModel":
        """The same robot with a point mass (kg) at the end effector: the plant of a model-mismatch run
        (driver `payload`, seed 002's 1 kg end load). The controller keeps the nominal model."""
        if mass_kg == 0.0:
            return self
        return replace(self, chain=self.chain.with_point_mass(float(mass_kg)),
                       payload_kg=self.payload_kg + float(mass_kg))


def _vector(spec, key, n, default=None, where=""):
    value = spec.get(key, default)
    if value is None:
        raise ConfigError(f"{where}: missing '{key}'")
    arr = np.array([value] * n if np.isscalar(value) else value, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(f"{where}: '{key}' needs {n} values, got {value!r}")
    return arr


def _resolve(name_or_path) -> Path:
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise ConfigError(f"robot file {path} not found")
        return path
    path = config_path("robots", f"{text}.yaml")
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ConfigError(f"unknown robot {text!r}: expected one of {known} or a path to a robot YAML")
    return path


_CACHE: dict[Path, RobotModel] = {}


def load_robot(name_or_path="omx_x") -> RobotModel:
    """Load a robot by config name ('omx_x', 'pelican', 'chen2003') or YAML path; ConfigError naming the problem.

    The YAML names its URDF (relative to the YAML), the joints, the end-effector link, gravity (m/s²), joint,
    velocity and torque limits and the closed-form kinematics; see config/robots/omx_x.yaml. Models are cached:
    loading the same file twice returns the same immutable object.
    """
    if isinstance(name_or_path, RobotModel):
        return name_or_path
    path = _resolve(name_or_path).resolve()
    if path in _CACHE:
        return _CACHE[path]
    try:
        spec = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read robot file {path}: {exc}") from exc
    where = f"robot file {path.name}"
    for key in ("urdf", "joints", "end_effector"):
        if key not in spec:
            raise ConfigError(f"{where}: missing '{key}'")
    joints = [str(j) for j in spec["joints"]]
    urdf = (path.parent / spec["urdf"]).resolve()
    chain = read_chain(urdf, joints, str(spec["end_effector"]))
    n = len(joints)
    gravity = np.array(spec.get("gravity", [0.0, 0.0, -9.81]), dtype=float)
    if gravity.shape != (3,):
        raise ConfigError(f"{where}: 'gravity' needs 3 values (m/s²)")
    chain_map = None
    if spec.get("chain_map") is not None:
        chain_map = np.array(spec["chain_map"], dtype=float)
        if chain_map.shape != (n, n) or abs(np.linalg.det(chain_map)) < 1e-12:
            raise ConfigError(f"{where}: 'chain_map' must be an invertible {n}x{n} matrix")
    lower = _vector(spec, "lower", n, chain.lower if chain_map is None else None, where)
    upper = _vector(spec, "upper", n, chain.upper if chain_map is None else None, where)
    if np.any(lower >= upper):
        raise ConfigError(f"{where}: every lower limit must be below its upper limit")
    velocity = _vector(spec, "velocity_limit", n, chain.velocity if chain_map is None else math.inf, where)
    torque = _vector(spec, "torque_limit", n, None, where)
    if np.any(torque <= 0):
        raise ConfigError(f"{where}: torque_limit must be > 0 N·m")

    kin_spec = spec.get("kinematics") or {}
    kind = kin_spec.get("type")
    kinematics = None
    if kind == "dh_rrrr":
        if n != 4:
            raise ConfigError(f"{where}: dh_rrrr kinematics needs 4 joints")
        kinematics = DHKinematics.from_config(kin_spec)
    elif kind == "planar_2r":
        if n != 2:
            raise ConfigError(f"{where}: planar_2r kinematics needs 2 joints")
        zero = np.zeros((1, n))
        e, o = np.empty((n, 3)), np.empty((n, 3))
        _dyn.chain_frames(zero[0], chain.joint_kind, chain.joint_xyz, chain.joint_rot, chain.axis, chain.com,
                          chain.inertia, e, o)
        pos, erot = np.empty((1, 3)), np.empty((1, 3, 3))
        _dyn.end_effector_batch(zero, chain.joint_kind, chain.joint_xyz, chain.joint_rot, chain.axis, chain.com,
                                chain.inertia, chain.ee_xyz, chain.ee_rot, pos, erot)
        kinematics = Planar2RKinematics.from_chain(e, o, pos[0])
    elif kind is not None:
        raise ConfigError(f"{where}: unknown kinematics type {kind!r} (expected dh_rrrr or planar_2r)")

    for arr in (lower, upper, velocity, torque, gravity):
        arr.setflags(write=False)
    inv = None
    if chain_map is not None:
        inv = np.linalg.inv(chain_map)
        chain_map.setflags(write=False)
        inv.setflags(write=False)
    model = RobotModel(str(spec.get("name", path.stem)), chain, tuple(joints), lower, upper, velocity, torque,
                       gravity, kinematics, chain_map, urdf, 0.0, str(spec.get("description", "")), inv)
    _CACHE[path] = model
    return model
