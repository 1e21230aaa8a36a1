"""Closed-form kinematics: seed 000 §II.A for the OpenMANIPULATOR-X, and a planar 2R arm for the 2-DOF robots.

Angles in rad, lengths in m. The URDF ↔ DH conversion of DESIGN §4 (θ = θ_offset + θ_sign · q) lives here and
nowhere else: `DHKinematics.to_dh` / `from_dh`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError


def wrap_angle(angle):
    """Wrap to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def _check_inputs(position, pitch):
    position = np.asarray(position, dtype=float)
    if position.shape != (3,):
        raise ValueError(f"target position must be 3 numbers (x, y, z in m), got shape {position.shape}")
    if not np.all(np.isfinite(position)) or (pitch is not None and not math.isfinite(float(pitch))):
        raise ValueError(f"target is not finite: position {position.tolist()}, pitch {pitch}")
    return position


def _check_limits(q, lower, upper, joint_names, tol=1e-9):
    for i, name in enumerate(joint_names):
        if not lower[i] - tol <= q[i] <= upper[i] + tol:
            raise ValueError(f"IK solution puts {name} at {q[i]:.4f} rad, outside its limits "
                             f"[{lower[i]:.4f}, {upper[i]:.4f}] rad")


def _elbow(elbow: str) -> str:
    if elbow not in ("up", "down"):
        raise ValueError(f"elbow must be 'up' or 'down', got {elbow!r}")
    return elbow


@dataclass(frozen=True)
class DHKinematics:
    """RRRR arm of seed 000 Table I: α1 = π/2, α2..4 = 0, d1, a2..a4; DH origin at `base_offset` in the world.

    The end-effector pitch of DESIGN §4 is pitch = −θ234 (= q2 + q3 + q4 for the OM-X).
    """

    base_offset: np.ndarray   # (3,) m
    d1: float
    a2: float
    a3: float
    a4: float
    theta_offset: np.ndarray  # (4,) rad, the DH angles at q = 0 (seed 000's θ_init)
    theta_sign: np.ndarray    # (4,) ±1

    @classmethod
    def from_config(cls, spec: dict) -> "DHKinematics":
        try:
            a = [float(v) for v in spec["a"]]
            if len(a) != 4 or abs(float(spec.get("alpha1", math.pi / 2)) - math.pi / 2) > 1e-12:
                raise ConfigError("dh_rrrr kinematics needs a: [a1, a2, a3, a4] and alpha1 = pi/2")
            offset = np.array(spec["theta_offset"], dtype=float)
            sign = np.array(spec["theta_sign"], dtype=float)
            base = np.array(spec.get("base_offset", [0.0, 0.0, 0.0]), dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"dh_rrrr kinematics: bad or missing field ({exc})") from exc
        if offset.shape != (4,) or sign.shape != (4,) or base.shape != (3,) or not np.all(np.abs(sign) == 1):
            raise ConfigError("dh_rrrr kinematics: theta_offset and theta_sign need 4 values (signs ±1), "
                              "base_offset 3")
        return cls(base, float(spec["d1"]), a[1], a[2], a[3], offset, sign)

    def to_dh(self, q):
        """URDF joint angles q (..., 4) → the paper's DH angles θ (DESIGN §4)."""
        return self.theta_offset + self.theta_sign * np.asarray(q, dtype=float)

    def from_dh(self, theta):
        """The paper's DH angles θ (..., 4) → URDF joint angles q."""
        return (np.asarray(theta, dtype=float) - self.theta_offset) * self.theta_sign

    def fk(self, q):
        """Seed 000 eq. (6) plus the base offset: end-effector position (..., 3) m in the world frame and
        pitch (...) rad."""
        th = self.to_dh(q)
        t1, t2 = th[..., 0], th[..., 1]
        t23 = t2 + th[..., 2]
        t234 = t23 + th[..., 3]
        reach = self.a4 * np.cos(t234) + self.a3 * np.cos(t23) + self.a2 * np.cos(t2)
        position = np.stack([np.cos(t1) * reach, np.sin(t1) * reach,
                             self.d1 + self.a4 * np.sin(t234) + self.a3 * np.sin(t23) + self.a2 * np.sin(t2)],
                            axis=-1)
        return position + self.base_offset, -t234

    def ik(self, position, pitch, elbow="up", *, lower, upper, joint_names):
        """Seed 000 eqs. (7)-(24): joint angles q (4,) placing the end effector at `position` (m, world frame)
        with `pitch` (rad). elbow 'up' is the branch with DH θ3 ≤ 0 (the upright pose of Fig. 1 is elbow-up).

        θ1 = atan2(Y, X) first (eq. 7; on the base axis, X = Y = 0, θ1 = 0 is taken); when that gives no solution
        within the limits, θ1 + π (the arm leaning back over its base, negative A) is tried. A uses X/cos θ1
        (eq. 10) or Y/sin θ1 (eq. 11), whichever divisor is larger. The half-angle quadratic (16) is solved in
        the cancellation-free form of (17)-(18). Raises ValueError naming the reason: not finite, out of
        reach, or solutions only outside the joint limits.
        """
        position = _check_inputs(position, pitch)
        elbow = _elbow(elbow)
        x, y, z = position - self.base_offset
        t1 = math.atan2(y, x) if math.hypot(x, y) > 1e-12 else 0.0
        errors = []
        for azimuth in (t1, float(wrap_angle(t1 + math.pi))):
            try:
                branches = self._solve_arm_plane(azimuth, x, y, z, -float(pitch))
            except ValueError as exc:
                errors.append(exc)
                continue
            branch = [s for s in branches if (s[2] <= 0.0) == (elbow == "up")]
            if not branch:
                errors.append(ValueError(f"target out of reach with the elbow {elbow}"))
                continue
            q = wrap_angle(self.from_dh(branch[0]))
            try:
                _check_limits(q, lower, upper, joint_names)
            except ValueError as exc:
                errors.append(exc)
                continue
            return q
        limit_errors = [e for e in errors if "limits" in str(e)]
        raise (limit_errors or errors)[0]

    def _solve_arm_plane(self, t1, x, y, z, t234):
        """Eqs. (8)-(24) for a given θ1: the (up to two) DH solutions [θ1, θ2, θ3, θ4]."""
        c1, s1 = math.cos(t1), math.sin(t1)
        big_a = (x / c1 if abs(c1) >= abs(s1) else y / s1) - self.a4 * math.cos(t234)        # eqs. (10)/(11)
        big_b = z - self.d1 - self.a4 * math.sin(t234)                                       # eq. (9)
        a, b = 2.0 * self.a2 * big_a, 2.0 * self.a2 * big_b                                  # eq. (13)
        c = self.a3**2 - big_a**2 - big_b**2 - self.a2**2                                   # eq. (14)
        disc = a * a + b * b - c * c
        scale = max(a * a + b * b, 1e-30)
        if disc < -1e-12 * scale:
            reach = math.hypot(big_a, big_b)
            raise ValueError(f"target out of reach: the wrist is {reach:.4f} m from joint 2, the arm spans "
                             f"[{abs(self.a2 - self.a3):.4f}, {self.a2 + self.a3:.4f}] m")
        root = math.sqrt(max(disc, 0.0))
        # (c − a) t² + 2 b t + (a + c) = 0 (eq. 16); roots (18) without cancellation.
        half = -(b + math.copysign(root, b))
        roots = []
        if abs(c - a) > 1e-15 * scale**0.5:
            roots.append(half / (c - a))
        if abs(half) > 1e-300:
            roots.append((a + c) / half)
        solutions = []
        for t in roots:
            t2 = math.atan2(2.0 * t, 1.0 - t * t)                                            # eqs. (19)-(20)
            cc = (big_a - self.a2 * math.cos(t2)) / self.a3                                  # eq. (21)
            dd = (big_b - self.a2 * math.sin(t2)) / self.a3                                  # eq. (22)
            t3 = float(wrap_angle(math.atan2(dd, cc) - t2))                                  # eq. (23)
            t4 = float(wrap_angle(t234 - t2 - t3))                                           # eq. (24)
            solutions.append(np.array([t1, t2, t3, t4]))
        if not solutions:
            raise ValueError("target out of reach: no real solution of seed 000 eq. (16)")
        return solutions


@dataclass(frozen=True)
class Planar2RKinematics:
    """Two revolute joints with parallel axes (normal n), links l1, l2 along the direction u0 at q = 0.

    In the plane basis (u0, v0 = n × u0) the end effector is at l1 (cos q1, sin q1) + l2 (cos q12, sin q12)
    from joint 1, and its pitch is q1 + q2 about n (chain angles). elbow 'up' is the branch with q2 ≥ 0.
    """

    origin: np.ndarray  # (3,) joint 1 in the world, m
    u0: np.ndarray      # (3,) unit
    v0: np.ndarray      # (3,) unit
    l1: float
    l2: float

    @classmethod
    def from_chain(cls, e, o, ee) -> "Planar2RKinematics":
        """From the world-frame joint axes e (2,3), origins o (2,3) and end-effector position (3,) at q = 0."""
        n = e[0]
        if abs(abs(float(n @ e[1])) - 1.0) > 1e-9 or float(n @ e[1]) < 0:
            raise ConfigError("planar_2r kinematics needs two parallel joint axes of the same sense")
        d1, d2 = o[1] - o[0], ee - o[1]
        d1, d2 = d1 - (d1 @ n) * n, d2 - (d2 @ n) * n
        l1, l2 = float(np.linalg.norm(d1)), float(np.linalg.norm(d2))
        if l1 <= 0 or l2 <= 0 or np.linalg.norm(np.cross(d1, d2)) > 1e-9 * l1 * l2 or float(d1 @ d2) < 0:
            raise ConfigError("planar_2r kinematics needs both links along one direction at q = 0")
        u0 = d1 / l1
        return cls(np.asarray(o[0], dtype=float), u0, np.cross(n, u0), l1, l2)

    def fk(self, q):
        q = np.asarray(q, dtype=float)
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        xp = self.l1 * np.cos(q1) + self.l2 * np.cos(q12)
        yp = self.l1 * np.sin(q1) + self.l2 * np.sin(q12)
        return self.origin + xp[..., None] * self.u0 + yp[..., None] * self.v0, q12

    def ik(self, position, pitch=None, elbow="up", *, lower=None, upper=None, joint_names=None):
        """Law-of-cosines IK in chain angles; `pitch` is ignored (two joints fix only the position)."""
        position = _check_inputs(position, None)
        elbow = _elbow(elbow)
        d = position - self.origin
        xp, yp = float(d @ self.u0), float(d @ self.v0)
        cos2 = (xp * xp + yp * yp - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        if not -1.0 - 1e-12 <= cos2 <= 1.0 + 1e-12:
            raise ValueError(f"target out of reach: {math.hypot(xp, yp):.4f} m from joint 1, the arm spans "
                             f"[{abs(self.l1 - self.l2):.4f}, {self.l1 + self.l2:.4f}] m")
        q2 = math.acos(min(1.0, max(-1.0, cos2))) * (1.0 if elbow == "up" else -1.0)
        q1 = math.atan2(yp, xp) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        return np.array([float(wrap_angle(q1)), q2])
