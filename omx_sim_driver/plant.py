"""The plant: arm rigid-body dynamics + XM430 servos, integrated one control period at a time.

Pure (no ROS). The robot model (omx_control.model.RobotModel) and the servos (servo.ServoBank) are arguments,
so the driver node, the GA tuner and the studies all run the same code. State q, q̇ has shape (n,) for one arm
or (B, n) for a batch of B independent arms (leading batch axis: the tuner's population).

Per period T = 1/rate: the servo gives the joint torque τ_m (ideal: held over T; dc_motor: per substep, the
electrical state advanced exactly with q̇ held), then `substeps` steps h = T/substeps of classical RK4 on
    M(q) q̈ + C(q, q̇) q̇ + G(q) = τ_m − τ_f(q̇)                     (seed 000 eq. 44, seed 001 eq. 2)
with τ_m held over each substep; friction τ_f = b q̇ (inside every RK4 stage) + F_c sign(q̇) (held over the
substep, never reversing the motion; a joint at rest sticks while |net torque| <= F_c) when enabled.
Joint limits are inelastic hard stops: after every substep
q is clamped to [lower, upper] and the outward velocity zeroed; a joint resting on a stop whose acceleration
points outward is held (q̈ = 0) and the free joints follow the reduced dynamics M_ff q̈_f = (τ − C q̇ − G)_f.
The whole substep loop runs in one numba kernel over the batch, calling the model's own numba kernel
(`RobotModel.forward_dynamics_kernel`), so the per-period Python overhead is a few calls.

A batch of rollouts (the GA tuner: B gain sets at once):

    servos = ServoBank(load_servo_params("xm430_w350"), (B, robot.n))
    plant = Plant(robot, servos, rate_hz=4000.0, substeps=1, q0=q_init)     # q_init (n,) or (B, n)
    for k in range(4000):                                                   # 1 s
        u = np.clip(law(plant.q, plant.dq, k), -4.0, 4.0)                   # (B, n) N·m
        plant.step(u / servos.torque_constant)                              # goal current, A
"""
from __future__ import annotations

import numba as nb
import numpy as np

from omx_control.model.dynamics import forward_dynamics as _model_fd
from omx_control.model.dynamics import forward_dynamics_mapped as _model_fd_mapped
from omx_control.model.dynamics import make_mapped_scratch

from .servo import ConfigError, ServoBank

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


def _drop_stale_kernel_cache() -> None:
    """This module's kernels embed the model's forward dynamics (omx_control/model/dynamics.py)."""
    from omx_control.kernel_cache import drop_stale_kernel_cache
    from omx_control.model import dynamics
    drop_stale_kernel_cache(__file__, [dynamics.__file__])


_drop_stale_kernel_cache()


@nb.njit(**_JIT)
def _accel(q, dq, tau, free, mapped, a_map, a_inv, args, scratch, ddq):
    """q̈ (robot coordinates) into ddq, joints with free = False held (q̈ = 0); robots with a chain_map through the
    model's `forward_dynamics_mapped` (the hold in robot coordinates). scratch = make_mapped_scratch(n)."""
    if mapped:
        _model_fd_mapped(q, dq, tau, free, a_map, a_inv, *args, ddq, scratch)
    else:
        ws, b, c, g = scratch[0], scratch[1], scratch[2], scratch[3]
        _model_fd(q, dq, tau, free, *args, ddq, ws, b, c, g)


@nb.njit(**_JIT)
def _stage(q, dq, tau, viscous, damp, v0, free, mapped, a_map, a_inv, args, scratch, tmp, ddq):
    """q̈ for one RK4 stage: held motor torque (and held Coulomb term) minus viscous friction b q̇ minus the
    motor's back-EMF damping d (q̇ − q̇_held)."""
    for i in range(q.shape[0]):
        tmp[i] = tau[i] - viscous[i] * dq[i] - damp[i] * (dq[i] - v0[i])
    _accel(q, dq, tmp, free, mapped, a_map, a_inv, args, scratch, ddq)


@nb.njit(**_JIT)
def integrate_period(args, scratch, q, dq, tau, damp, h, nsub, lower, upper, viscous, coulomb, mapped, a_map,
                     a_inv):
    """Advance every arm of the batch by nsub RK4 substeps of h seconds with τ (B, n) held; in place.
    damp (B, n) N·m·s/rad: the motor torque's slope against q̇ within a substep (dc_motor back-EMF; 0 = ideal).

    args: the model arrays of RobotModel.forward_dynamics_kernel (its kernel, omx_control.model.dynamics.
    forward_dynamics, is called as a module global so that numba caches this function across processes),
    scratch = make_mapped_scratch(n) (per thread).
    q, dq (B, n) rad, rad/s; lower/upper (n,) rad; viscous (n,) N·m·s/rad, coulomb (n,) N·m (zeros = off).
    """
    _integrate_arms(0, q.shape[0], args, scratch, q, dq, tau, damp, h, nsub, lower, upper, viscous, coulomb, mapped,
                    a_map, a_inv)


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", parallel=True)
def integrate_period_parallel(args, q, dq, tau, damp, h, nsub, lower, upper, viscous, coulomb, mapped, a_map,
                              a_inv, chunks):
    """`integrate_period` with the batch split into `chunks` slices run on numba's threads (own scratch each)."""
    nb_arms, n = q.shape
    for t in nb.prange(chunks):
        scratch = make_mapped_scratch(n)
        _integrate_arms(t * nb_arms // chunks, (t + 1) * nb_arms // chunks, args, scratch, q, dq, tau, damp, h,
                        nsub, lower, upper, viscous, coulomb, mapped, a_map, a_inv)


@nb.njit(**_JIT)
def _integrate_arms(lo, hi, args, scratch, q, dq, tau, damp, h, nsub, lower, upper, viscous, coulomb, mapped, a_map,
                    a_inv):
    """The substep loop of `integrate_period` for arms lo..hi-1."""
    n = q.shape[1]
    free = np.ones(n, dtype=np.bool_)
    tq = np.empty(n)
    k1v, k2v, k3v, k4v = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    qs, vs, tmp = np.empty(n), np.empty(n), np.empty(n)
    v0 = np.empty(n)
    stick = np.zeros(n)
    for s in range(lo, hi):
        qa, va = q[s], dq[s]
        for _k in range(nsub):
            for i in range(n):
                v0[i] = va[i]
                sgn = 1.0 if va[i] > 0.0 else (-1.0 if va[i] < 0.0 else 0.0)
                tq[i] = tau[s, i] - coulomb[i] * sgn
                free[i] = True
                stick[i] = 0.0
            # Joints resting on a stop and pushed outward are held (reduced dynamics of the free ones). A joint
            # at rest with Coulomb friction: friction opposes the acceleration it would have; if that reverses
            # the acceleration, static friction holds it (stiction) instead of letting it creep.
            for _it in range(2 * n + 1):    # each joint changes state at most twice
                _stage(qa, va, tq, viscous, damp[s], v0, free, mapped, a_map, a_inv, args, scratch, tmp, k1v)
                changed = False
                for i in range(n):
                    if not free[i]:
                        continue
                    if ((qa[i] <= lower[i] and va[i] <= 0.0 and k1v[i] < 0.0)
                            or (qa[i] >= upper[i] and va[i] >= 0.0 and k1v[i] > 0.0)):
                        free[i] = False
                        va[i] = 0.0
                        tq[i] = tau[s, i]
                        changed = True
                    elif coulomb[i] > 0.0 and va[i] == 0.0:
                        if stick[i] == 0.0 and k1v[i] != 0.0:      # friction against the tendency
                            stick[i] = 1.0 if k1v[i] > 0.0 else -1.0
                            tq[i] = tau[s, i] - coulomb[i] * stick[i]
                            changed = True
                        elif stick[i] != 0.0 and k1v[i] * stick[i] <= 0.0:   # cannot break away
                            free[i] = False
                            tq[i] = tau[s, i]
                            changed = True
                if not changed:
                    break
            # classical RK4 on (q, q̇); k1 computed above with the final hold set
            for i in range(n):
                qs[i] = qa[i] + 0.5 * h * va[i]
                vs[i] = va[i] + 0.5 * h * k1v[i]
            _stage(qs, vs, tq, viscous, damp[s], v0, free, mapped, a_map, a_inv, args, scratch, tmp, k2v)
            for i in range(n):
                k2q = va[i] + 0.5 * h * k1v[i]
                qs[i] = qa[i] + 0.5 * h * k2q
                vs[i] = va[i] + 0.5 * h * k2v[i]
            _stage(qs, vs, tq, viscous, damp[s], v0, free, mapped, a_map, a_inv, args, scratch, tmp, k3v)
            for i in range(n):
                k3q = va[i] + 0.5 * h * k2v[i]
                qs[i] = qa[i] + h * k3q
                vs[i] = va[i] + h * k3v[i]
            _stage(qs, vs, tq, viscous, damp[s], v0, free, mapped, a_map, a_inv, args, scratch, tmp, k4v)
            for i in range(n):
                k2q = va[i] + 0.5 * h * k1v[i]
                k3q = va[i] + 0.5 * h * k2v[i]
                k4q = va[i] + h * k3v[i]
                qa[i] += h / 6.0 * (va[i] + 2.0 * k2q + 2.0 * k3q + k4q)
                va[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i])
                if coulomb[i] > 0.0 and v0[i] * va[i] < 0.0:
                    va[i] = 0.0                        # Coulomb friction stops a joint, never reverses it
                # inelastic hard stop
                if qa[i] < lower[i]:
                    qa[i] = lower[i]
                    if va[i] < 0.0:
                        va[i] = 0.0
                elif qa[i] > upper[i]:
                    qa[i] = upper[i]
                    if va[i] > 0.0:
                        va[i] = 0.0


class Plant:
    """An arm (or a batch of B arms) driven by a ServoBank, advanced one control period per `step()`.

    robot: RobotModel (the plant's truth; `payload_kg` adds a point mass at the end effector, for model
    mismatch). servos: ServoBank whose `shape` is (n,) or (B, n); it holds the goal currents. rate_hz: the
    control rate (period T = 1/rate); substeps: RK4 steps per period. q0, dq0: initial state, broadcast to
    the servos' shape (rad, rad/s). friction: apply the servo config's viscous + Coulomb friction.
    threads: > 1 splits a batch over that many numba threads (same results bit for bit; worth it only on free
    cores).
    """

    def __init__(self, robot, servos: ServoBank, *, rate_hz: float, substeps: int = 4, q0=None, dq0=None,
                 payload_kg: float = 0.0, friction: bool = False, threads: int = 1):
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ConfigError(f"rate must be > 0 Hz, got {rate_hz!r}")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ConfigError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not np.isfinite(payload_kg) or payload_kg < 0:
            raise ConfigError(f"payload must be >= 0 kg, got {payload_kg!r}")
        if isinstance(threads, bool) or int(threads) != threads or not 1 <= threads <= nb.config.NUMBA_NUM_THREADS:
            raise ConfigError(f"threads must be an integer 1..{nb.config.NUMBA_NUM_THREADS}, got {threads!r}")
        if servos.n != robot.n:
            raise ConfigError(f"{servos.n} servos for the {robot.n} joints of robot {robot.name!r}")
        self.robot = robot.with_payload(float(payload_kg)) if payload_kg else robot
        self.servos = servos
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.substeps = int(substeps)
        self.friction = bool(friction)
        self.shape = servos.shape
        n = robot.n
        q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
        dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, dtype=float)
        try:
            q = np.broadcast_to(q0, self.shape)
            dq = np.broadcast_to(dq0, self.shape)
        except ValueError:
            raise ConfigError(f"initial positions of shape {q0.shape} do not fit {self.shape} joints") from None
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise ConfigError("initial positions and velocities must be finite")
        lower, upper = np.asarray(self.robot.lower, float), np.asarray(self.robot.upper, float)
        if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
            raise ConfigError(f"initial positions {np.asarray(q0).tolist()} rad outside the joint limits "
                              f"[{lower.tolist()}, {upper.tolist()}]")
        self._q = np.ascontiguousarray(np.clip(q, lower, upper).reshape(-1, n))
        self._dq = np.ascontiguousarray(dq.reshape(-1, n)).copy()
        self._lower, self._upper = np.ascontiguousarray(lower), np.ascontiguousarray(upper)
        zeros = np.zeros(n)
        self._viscous = servos.viscous_nm_s_per_rad.copy() if self.friction else zeros
        self._coulomb = servos.coulomb_nm.copy() if self.friction else zeros.copy()
        self._fd, self._args, _ = self.robot.forward_dynamics_kernel()
        self._scratch = make_mapped_scratch(n)
        if self._fd is not _model_fd:
            raise ConfigError(f"robot {self.robot.name!r}: the plant integrates omx_control.model.dynamics "
                              f"kernels only, got {self._fd!r}")
        cmap = getattr(self.robot, "chain_map", None)
        self._mapped = cmap is not None
        self._a_map = np.eye(n) if cmap is None else np.ascontiguousarray(cmap, dtype=float)
        self._a_inv = np.eye(n) if cmap is None else np.ascontiguousarray(np.linalg.inv(cmap))
        self._no_damping = np.zeros_like(self._q)
        self.threads = min(int(threads), len(self._q))
        self.time_s = 0.0
        self.steps = 0

    # ---------------------------------------------------------------------------------------------- state
    @property
    def q(self) -> np.ndarray:
        """Joint positions, rad, shape (n,) or (B, n) (a copy)."""
        return self._q.reshape(self.shape).copy()

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, rad/s, shape (n,) or (B, n) (a copy)."""
        return self._dq.reshape(self.shape).copy()

    def set_state(self, q, dq=None) -> None:
        """Place the arm(s) at q (rad), q̇ (rad/s, default 0); positions are clamped into the limits."""
        n = self.robot.n
        self._q[...] = np.clip(np.broadcast_to(np.asarray(q, float), self.shape).reshape(-1, n),
                               self._lower, self._upper)
        self._dq[...] = 0.0 if dq is None else np.broadcast_to(np.asarray(dq, float), self.shape).reshape(-1, n)

    def report(self):
        """(position rad, velocity rad/s, present current A, effort N·m) as the servos report them."""
        return self.servos.report(self._q.reshape(self.shape), self._dq.reshape(self.shape))

    def warm_up(self) -> None:
        """Load the compiled kernels (numba's cache: ~15 ms on first use) on scratch copies of the state, so
        that the first real period costs what every other one does. The plant's state is not touched."""
        q, dq = self._q[:1].copy(), self._dq[:1].copy()
        zeros = np.zeros_like(q)
        integrate_period(self._args, self._scratch, q, dq, zeros, zeros, 1e-6, 1, self._lower, self._upper,
                         self._viscous, self._coulomb, self._mapped, self._a_map, self._a_inv)
        if self.servos.motor_model == "dc_motor":
            from .servo import dc_current_step
            dc_current_step(np.zeros(2), 0.1, 0.0, 1e-3, 1.0, 1e-3, 1.0, 10.0, 12.0)
            dc_current_step(np.zeros(2), 0.1, 0.0, 1e-3, 1.0, 1e-3, 1.0, 10.0)

    # ----------------------------------------------------------------------------------------------- time
    def _integrate(self, tau, damp, h, nsub) -> None:
        if self.threads > 1:
            nb.set_num_threads(self.threads)
            integrate_period_parallel(self._args, self._q, self._dq, tau, damp, h, nsub, self._lower, self._upper,
                                      self._viscous, self._coulomb, self._mapped, self._a_map, self._a_inv,
                                      self.threads)
        else:
            integrate_period(self._args, self._scratch, self._q, self._dq, tau, damp, h, nsub, self._lower,
                             self._upper, self._viscous, self._coulomb, self._mapped, self._a_map, self._a_inv)

    def write_goal_current(self, goal_current_a) -> np.ndarray:
        """Goal Current bus write (A, shape of the servos); returns the accepted mask (see ServoBank)."""
        return self.servos.write_goal_current(goal_current_a)

    def step(self, goal_current_a=None) -> None:
        """Advance one control period (optionally writing a goal current first), then the firmware timers."""
        if goal_current_a is not None:
            self.servos.write_goal_current(goal_current_a)
        n = self.robot.n
        h = self.period_s / self.substeps
        servos = self.servos
        if servos.motor_model == "ideal":
            tau = np.ascontiguousarray(servos.motor_torque(self.period_s, self._dq.reshape(self.shape)),
                                       dtype=float).reshape(-1, n)
            self._integrate(tau, self._no_damping, h, self.substeps)
        else:
            for _ in range(self.substeps):
                dq_start = self._dq.copy()
                tau = np.ascontiguousarray(servos.motor_torque(h, dq_start.reshape(self.shape)),
                                           dtype=float).reshape(-1, n)
                damp = np.ascontiguousarray(servos.back_emf_damping, dtype=float).reshape(-1, n)
                self._integrate(tau, damp, h, 1)
                servos.follow_velocity(dq_start.reshape(self.shape), self._dq.reshape(self.shape))
        servos.tick(self.period_s)
        self.steps += 1
        self.time_s = self.steps * self.period_s
