"""DYNAMIXEL XM430-W350-T in current-control mode (Operating Mode 0), vectorised over joints.

Pure numpy + one numba element loop (no ROS). Every array of servo state has shape `shape` = (n,) for one
arm or (B, n) for a batch of B independent arms (the GA tuner). SI units inside (A, N·m, rad, rad/s, s); the control table's raw
units (2.69 mA, 4096 pulse/rev, 0.229 rpm, 20 ms) appear only in `RawUnits`, the one place they are
converted.

Behaviours (DESIGN §6, issue 3):
- Goal Current: clamped to the Current Limit; with `quantize` also rounded to the 2.69 mA LSB as the
  firmware stores it, and present current / position / velocity reported at the servo's resolutions.
- Torque Enable (addr 64): torque off -> no current, no torque.
- Bus Watchdog (addr 98, 20 ms units, 0 = off; the servo's factory default is 0): armed by the first accepted
  goal write (so a controller that starts after the driver does not find it tripped), then no accepted goal
  write within the window -> goal current 0, the register reads -1 and goal writes are refused until re-armed
  (reboot or torque enable; either waits for a first write again).
- Overload: goal current held at the Current Limit longer than `overload_time_s` -> Hardware Error Status
  bit 5; the Shutdown mask (default 52 = bits 2, 4, 5) turns the torque off until a reboot.
- Motor models: `ideal` (torque = k_t · clamped goal current at once, seed 000's setting) and `dc_motor`
  (seed 001 eqs. (1)-(2) with the current loop of eq. (33), `dc_current_step`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np
import yaml

from omx_control.errors import ConfigError

MOTOR_MODELS = ("ideal", "dc_motor")
#: Longest integration step (s) dc_motor wants: the back-EMF damping of the voltage-saturated motor (K_t K_b / R_a
#: = 0.80 N·m·s/rad) is stiff on the OM-X's wrist joint; 5 steps a 4 kHz period are converged (the tuner's L within
#: 2.5e-5 of 20 steps on the Table III sets), 1 is not (L 5 % high). Used by the driver's (lockstep) and the
#: tuner's automatic substeps (`dc_motor_substeps`).
DC_MOTOR_STEP_S = 50e-6
OVERLOAD_BIT = 5
HARDWARE_ERROR_BITS = {0: "input voltage", 2: "overheating", 3: "motor encoder",
                       4: "electrical shock", 5: "overload"}
WATCHDOG_TRIPPED = -1
_TIME_EPS = 1e-9  # s, tolerance when comparing accumulated firmware timers with a window


def dc_motor_substeps(rate_hz: float) -> int:
    """Integration steps per control period of 1/rate_hz s, each at most DC_MOTOR_STEP_S (5 at 4 kHz, 20 at 1 kHz):
    the driver's (lockstep) and the tuner's automatic substeps for dc_motor."""
    return max(1, math.ceil(1.0 / (rate_hz * DC_MOTOR_STEP_S) - 1e-9))


# --------------------------------------------------------------------------------------------- raw units
@dataclass(frozen=True)
class RawUnits:
    """The control table's units (e-Manual) and the conversions SI <-> raw, the only place they happen."""
    current_a_per_lsb: float = 2.69e-3
    position_pulses_per_rev: int = 4096
    position_center_pulse: int = 2048
    velocity_rpm_per_lsb: float = 0.229
    bus_watchdog_s_per_lsb: float = 0.020

    @property
    def position_rad_per_pulse(self) -> float:
        return 2.0 * math.pi / self.position_pulses_per_rev

    @property
    def velocity_rad_s_per_lsb(self) -> float:
        return self.velocity_rpm_per_lsb * 2.0 * math.pi / 60.0

    def current_to_raw(self, current_a):
        """A -> Goal/Present Current LSB (int64, rounded)."""
        return np.rint(np.asarray(current_a, dtype=float) / self.current_a_per_lsb).astype(np.int64)

    def raw_to_current(self, raw):
        """Current LSB -> A."""
        return np.asarray(raw, dtype=float) * self.current_a_per_lsb

    def position_to_raw(self, position_rad):
        """URDF angle, rad -> Present Position pulses (2048 = zero angle)."""
        pulses = np.rint(np.asarray(position_rad, dtype=float) / self.position_rad_per_pulse)
        return pulses.astype(np.int64) + self.position_center_pulse

    def raw_to_position(self, raw):
        """Present Position pulses -> rad."""
        return (np.asarray(raw, dtype=float) - self.position_center_pulse) * self.position_rad_per_pulse

    def velocity_to_raw(self, velocity_rad_s):
        """rad/s -> Present Velocity LSB (0.229 rpm)."""
        return np.rint(np.asarray(velocity_rad_s, dtype=float) / self.velocity_rad_s_per_lsb).astype(np.int64)

    def raw_to_velocity(self, raw):
        """Present Velocity LSB -> rad/s."""
        return np.asarray(raw, dtype=float) * self.velocity_rad_s_per_lsb

    def watchdog_window_s(self, register):
        """Bus Watchdog register value (20 ms units) -> window in s."""
        return float(register) * self.bus_watchdog_s_per_lsb


# ---------------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class DcMotorParams:
    """Electrical constants at the output shaft (seed 001 eq. (1), current loop eq. (33)); (n,) or scalar."""
    resistance_ohm: np.ndarray          # R_a
    inductance_h: np.ndarray            # L
    back_emf_v_s_per_rad: np.ndarray    # K_b
    current_loop_gain_ohm: np.ndarray   # beta
    supply_voltage_v: np.ndarray        # |u| limit when saturate_voltage
    saturate_voltage: bool


@dataclass(frozen=True)
class ServoParams:
    """One servo type's data (config/servos/*.yaml). Per-joint values are scalars or length-n tuples."""
    model: str
    units: RawUnits | None
    torque_constant_nm_per_a: np.ndarray
    current_limit_a: np.ndarray
    current_limit_max_a: np.ndarray | None
    overload_time_s: float
    shutdown_mask: int
    bus_watchdog_max: int
    dc_motor: DcMotorParams | None
    coulomb_nm: np.ndarray
    viscous_nm_s_per_rad: np.ndarray
    source: str = ""

    def with_overrides(self, *, torque_constant_nm_per_a=None, current_limit_a=None,
                       overload_time_s=None) -> "ServoParams":
        """Copy with the driver's parameters applied (None keeps the YAML value); validated."""
        changes = {}
        if torque_constant_nm_per_a is not None:
            changes["torque_constant_nm_per_a"] = _positive_array(
                torque_constant_nm_per_a, "torque_constant", self.source)
        if current_limit_a is not None:
            limit = _positive_array(current_limit_a, "current_limit", self.source)
            if self.current_limit_max_a is not None and np.any(
                    limit > self.current_limit_max_a * (1.0 + 1e-9)):
                raise ConfigError(f"current_limit {limit.tolist()} A exceeds the register maximum "
                                  f"{np.max(self.current_limit_max_a):.4f} A of {self.model}")
            changes["current_limit_a"] = limit
        if overload_time_s is not None:
            changes["overload_time_s"] = _positive_float(overload_time_s, "overload_time", self.source)
        return dataclasses.replace(self, **changes)


def _where(source):
    return f" in {source}" if source else ""


def _positive_array(value, name, source="", allow_zero=False):
    try:
        arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.array(float(value))
    except (TypeError, ValueError):
        raise ConfigError(f"{name}{_where(source)} must be a number or a list of numbers, got {value!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or (not allow_zero and np.any(arr == 0.0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}{_where(source)} must be finite and {bound}, got {value!r}")
    return arr


def _positive_float(value, name, source=""):
    arr = _positive_array(value, name, source)
    if arr.ndim:
        raise ConfigError(f"{name}{_where(source)} must be a single number, got {value!r}")
    return float(arr)


def resolve_servo_config(name_or_path: str | Path) -> Path:
    """'xm430_w350' -> config/servos/xm430_w350.yaml; an existing path is returned as is."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"servo config file {path} not found")
        return path
    from omx_control.config import config_path
    found = config_path("servos", f"{name_or_path}.yaml")
    if not found.is_file():
        raise ConfigError(f"unknown servo config {name_or_path!r} (no {found})")
    return found


def load_servo_params(name_or_path: str | Path = "xm430_w350") -> ServoParams:
    """Read and validate a servo YAML (config/servos/). Raises ConfigError naming what is wrong."""
    path = resolve_servo_config(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"servo config {path} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"servo config {path} must be a mapping")
    return servo_params_from_dict(data, source=str(path))


def servo_params_from_dict(data: dict, source: str = "") -> ServoParams:
    """Build ServoParams from the YAML schema of config/servos/xm430_w350.yaml."""
    def need(mapping, key, where=""):
        if key not in mapping:
            raise ConfigError(f"missing key {where}{key!r}{_where(source)}")
        return mapping[key]

    units = None
    if "units" in data:
        u = data["units"]
        if not isinstance(u, dict):
            raise ConfigError(f"'units'{_where(source)} must be a mapping")
        units = RawUnits(
            current_a_per_lsb=_positive_float(need(u, "current_a_per_lsb", "units."), "units.current_a_per_lsb", source),
            position_pulses_per_rev=int(_positive_float(need(u, "position_pulses_per_rev", "units."),
                                                        "units.position_pulses_per_rev", source)),
            position_center_pulse=int(u.get("position_center_pulse", 0)),
            velocity_rpm_per_lsb=_positive_float(need(u, "velocity_rpm_per_lsb", "units."),
                                                 "units.velocity_rpm_per_lsb", source),
            bus_watchdog_s_per_lsb=_positive_float(u.get("bus_watchdog_s_per_lsb", 0.020),
                                                   "units.bus_watchdog_s_per_lsb", source))
    k_t = _positive_array(need(data, "torque_constant_nm_per_a"), "torque_constant_nm_per_a", source)
    limit_max = None
    if "current_limit_lsb" in data:
        if units is None:
            raise ConfigError(f"current_limit_lsb{_where(source)} needs a 'units' section")
        limit = _positive_array(data["current_limit_lsb"], "current_limit_lsb", source) * units.current_a_per_lsb
        limit_max = _positive_array(data.get("current_limit_max_lsb", data["current_limit_lsb"]),
                                    "current_limit_max_lsb", source) * units.current_a_per_lsb
    else:
        limit = _positive_array(need(data, "current_limit_a"), "current_limit_a", source)
    dc = None
    if "dc_motor" in data:
        d = data["dc_motor"]
        if not isinstance(d, dict):
            raise ConfigError(f"'dc_motor'{_where(source)} must be a mapping")
        saturate = d.get("saturate_voltage", False)
        if not isinstance(saturate, bool):
            raise ConfigError(f"dc_motor.saturate_voltage{_where(source)} must be true or false")
        dc = DcMotorParams(
            resistance_ohm=_positive_array(need(d, "resistance_ohm", "dc_motor."), "dc_motor.resistance_ohm", source),
            inductance_h=_positive_array(need(d, "inductance_h", "dc_motor."), "dc_motor.inductance_h", source),
            back_emf_v_s_per_rad=_positive_array(need(d, "back_emf_v_s_per_rad", "dc_motor."),
                                                 "dc_motor.back_emf_v_s_per_rad", source, allow_zero=True),
            current_loop_gain_ohm=_positive_array(need(d, "current_loop_gain_ohm", "dc_motor."),
                                                  "dc_motor.current_loop_gain_ohm", source),
            supply_voltage_v=_positive_array(d.get("supply_voltage_v", 0.0), "dc_motor.supply_voltage_v",
                                             source, allow_zero=not saturate),
            saturate_voltage=saturate)
    friction = data.get("friction") or {}
    if not isinstance(friction, dict):
        raise ConfigError(f"'friction'{_where(source)} must be a mapping")
    shutdown = data.get("shutdown_mask", 1 << OVERLOAD_BIT)
    if not isinstance(shutdown, int) or not 0 <= shutdown <= 255:
        raise ConfigError(f"shutdown_mask{_where(source)} must be an integer 0..255, got {shutdown!r}")
    watchdog_max = data.get("bus_watchdog_max_lsb", 127)
    if not isinstance(watchdog_max, int) or watchdog_max < 0:
        raise ConfigError(f"bus_watchdog_max_lsb{_where(source)} must be a non-negative integer")
    return ServoParams(
        model=str(data.get("model", Path(source).stem if source else "servo")),
        units=units,
        torque_constant_nm_per_a=k_t,
        current_limit_a=limit,
        current_limit_max_a=limit_max,
        overload_time_s=_positive_float(data.get("overload_time_s", 1.0), "overload_time_s", source),
        shutdown_mask=shutdown,
        bus_watchdog_max=watchdog_max,
        dc_motor=dc,
        coulomb_nm=_positive_array(friction.get("coulomb_nm", 0.0), "friction.coulomb_nm", source, allow_zero=True),
        viscous_nm_s_per_rad=_positive_array(friction.get("viscous_nm_s_per_rad", 0.0),
                                             "friction.viscous_nm_s_per_rad", source, allow_zero=True),
        source=source)


def per_joint(value, n: int, name: str) -> np.ndarray:
    """Scalar or length-n parameter -> (n,) float array; ConfigError on a length mismatch."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ConfigError(f"{name} has {arr.size} values for {n} joints")
    return arr.copy()


# ------------------------------------------------------------------------------------- electrical dynamics
def dc_current_step(current_a, goal_current_a, velocity_rad_s, dt_s, resistance_ohm, inductance_h,
                    back_emf_v_s_per_rad, loop_gain_ohm, supply_voltage_v=None, return_slope=False):
    """Exact step of the armature current over dt with the goal and the joint velocity held.

    Seed 001 eq. (1) L dI/dt + R_a I + K_b q̇ = u with the servo's current loop eq. (33) u = β (I* − I),
    optionally |u| ≤ V_supply. With I*, q̇ fixed this is a scalar ODE whose right side is piecewise linear and
    decreasing in I, so I moves monotonically to its unique equilibrium, crossing at most two saturation
    boundaries; each piece is an exact exponential (stable for any dt, however stiff: L/(R_a+β) ≈ 0.4 µs).

    All arguments broadcast against `current_a` (A, shape (..., n)); velocity rad/s; dt s. Returns
    (I at the end of the step, mean I over the step), both A — the mean is the torque-producing current to
    hold over the step (τ = K_m I, eq. (2)). With return_slope also ∂I_eq/∂q̇ (A·s/rad) of the piece the
    current ends on: −K_b/(R_a+β) in the loop's linear range, −K_b/R_a at the supply limit — the back-EMF
    damping the plant applies inside its RK4 stages (the electrical state settles in microseconds, so within
    a substep I follows q̇ along that slope).
    """
    i0, goal, dq, r, ind, kb, beta = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (current_a, goal_current_a, velocity_rad_s, resistance_ohm,
                                                inductance_h, back_emf_v_s_per_rad, loop_gain_ohm)))
    shape = i0.shape
    saturate = supply_voltage_v is not None
    v = np.broadcast_to(np.asarray(supply_voltage_v if saturate else 0.0, dtype=float), shape)
    flat = [np.ascontiguousarray(x, dtype=float).reshape(-1) for x in (i0, goal, dq, r, ind, kb, beta, v)]
    i_end, i_mean, slope = (np.empty(flat[0].size) for _ in range(3))
    _dc_step_kernel(*flat, float(dt_s), saturate, i_end, i_mean, slope)
    i_end, i_mean, slope = i_end.reshape(shape), i_mean.reshape(shape), slope.reshape(shape)
    return (i_end, i_mean, slope) if return_slope else (i_end, i_mean)


@nb.njit(cache=True, nogil=True)
def _dc_step_kernel(i0, goal, dq, r, ind, kb, beta, v, dt, saturate, i_end, i_mean, slope):
    """Element loop of `dc_current_step` (flat arrays)."""
    for k in range(i0.size):
        i_end[k], i_mean[k], slope[k] = dc_step(i0[k], goal[k], dq[k], r[k], ind[k], kb[k], beta[k], v[k], dt,
                                                saturate)


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def dc_step(i0, goal, dq, r, ind, kb, beta, v, dt, saturate):
    """One servo of `dc_current_step`, scalars: (I at the end, mean I, ∂I_eq/∂q̇) after dt with the goal I* and
    q̇ held; exact exponential pieces, at most three (v: supply voltage, used when `saturate`). The compiled
    rollouts of the GA tuner call it per joint and sample."""
    emf = kb * dq
    rb = r + beta
    a_lin = rb / ind
    i_lin = (beta * goal - emf) / rb
    i = i0
    if not saturate:
        return (i_lin + (i - i_lin) * math.exp(-a_lin * dt),
                i_lin + (i - i_lin) * (-math.expm1(-a_lin * dt)) / (a_lin * dt), -kb / rb)
    lo = goal - v / beta       # below lo the loop asks for more than +V: u = +V
    hi = goal + v / beta       # above hi: u = -V
    a_sat = r / ind
    i_pos = (v - emf) / r      # equilibrium of the u = +V piece
    i_neg = (-v - emf) / r
    i_eq = i_pos if i_lin < lo else (i_neg if i_lin > hi else i_lin)
    remaining = dt
    charge = 0.0
    for _piece in range(3):
        # the piece I is on; on a boundary, the side towards the equilibrium
        pos = i < lo or (i == lo and i_eq < lo)
        neg = i > hi or (i == hi and i_eq > hi)
        has_bound = False
        bound = 0.0
        if pos:
            rate, target = a_sat, i_pos
            if target > lo:
                has_bound, bound = True, lo
        elif neg:
            rate, target = a_sat, i_neg
            if target < hi:
                has_bound, bound = True, hi
        else:
            rate, target = a_lin, i_lin
            if target > hi:
                has_bound, bound = True, hi
            elif target < lo:
                has_bound, bound = True, lo
        cross = False
        tau = remaining
        if has_bound:
            ratio = (i - target) / (bound - target)
            if ratio >= 1.0:
                t_cross = math.log(ratio) / rate
                if t_cross < remaining:
                    cross, tau = True, t_cross
        decay = -math.expm1(-rate * tau)
        charge += target * tau + (i - target) * decay / rate
        i = bound if cross else target + (i - target) * (1.0 - decay)
        remaining -= tau
        if not cross:
            break
    saturated = i < lo or i > hi or (i == lo and i_eq < lo) or (i == hi and i_eq > hi)
    return i, charge / dt, -kb / (r if saturated else rb)


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def ideal_joint_torque(goal_current_a, torque_constant, current_limit_a, current_a_per_lsb, quantize):
    """Joint torque (N·m) of the ideal motor for one goal-current write (A): `ServoBank.clamp_goal` (clamp to
    ±Current Limit, then the 2.69 mA LSB with `quantize`) followed by the ideal `motor_torque`, τ = k_t · goal.
    The scalar twin of those two methods for compiled rollouts (the GA tuner); test/test_tuner.py checks that
    both give the same numbers. Torque enabled, no watchdog trip, no overload latched (a 1 s tuning rollout
    never reaches the 1 s overload window with |goal| below the limit)."""
    goal = min(max(goal_current_a, -current_limit_a), current_limit_a)
    if quantize:
        goal = np.rint(goal / current_a_per_lsb) * current_a_per_lsb
    return torque_constant * goal


@nb.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def quantized_reading(value, resolution):
    """A reading at the servo's resolution (rad per pulse, rad/s per LSB): what `ServoBank.report` gives with
    `quantize` (raw_to_position(position_to_raw(q)) = rint(q / res) · res exactly: the 2048 centre cancels)."""
    return np.rint(value / resolution) * resolution


# ---------------------------------------------------------------------------------------------- the servos
class ServoBank:
    """The firmware and motor of n servos (or B × n for a batch of arms): state arrays of shape `shape`.

    Call order per control period T: `write_goal_current` (a bus write, when a command arrives), then for each
    integration substep h `motor_torque(h, q̇)`, then `tick(T)` (firmware timers: watchdog, overload).
    """

    def __init__(self, params: ServoParams, shape, *, motor_model: str = "ideal", quantize: bool = False,
                 bus_watchdog: int = 0):
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        n = shape[-1]
        if motor_model not in MOTOR_MODELS:
            raise ConfigError(f"motor_model must be one of {', '.join(MOTOR_MODELS)}, got {motor_model!r}")
        if motor_model == "dc_motor" and params.dc_motor is None:
            raise ConfigError(f"motor_model dc_motor needs a dc_motor section in {params.source or params.model}")
        if quantize and params.units is None:
            raise ConfigError(f"quantize needs raw units ('units' section) in {params.source or params.model}")
        if isinstance(bus_watchdog, bool) or not isinstance(bus_watchdog, (int, np.integer)) \
                or not 0 <= bus_watchdog <= params.bus_watchdog_max:
            raise ConfigError(f"bus_watchdog must be an integer 0..{params.bus_watchdog_max} (20 ms units, 0 = off),"
                              f" got {bus_watchdog!r}")
        if bus_watchdog and params.units is None:
            raise ConfigError("bus_watchdog needs raw units ('units' section) in the servo config")
        self.params = params
        self.shape = shape
        self.n = n
        self.motor_model = motor_model
        self.quantize = bool(quantize)
        self.units = params.units
        self.torque_constant = per_joint(params.torque_constant_nm_per_a, n, "torque_constant")
        limit = per_joint(params.current_limit_a, n, "current_limit")
        if self.quantize:  # the register holds an integer number of LSB
            limit = np.floor(limit / self.units.current_a_per_lsb + 1e-6) * self.units.current_a_per_lsb
        self.current_limit_a = limit
        self.bus_watchdog = int(bus_watchdog)
        self.watchdog_window_s = self.units.watchdog_window_s(bus_watchdog) if bus_watchdog else 0.0
        self.overload_time_s = params.overload_time_s
        if motor_model == "dc_motor":
            d = params.dc_motor
            self._dc = (per_joint(d.resistance_ohm, n, "dc_motor.resistance_ohm"),
                        per_joint(d.inductance_h, n, "dc_motor.inductance_h"),
                        per_joint(d.back_emf_v_s_per_rad, n, "dc_motor.back_emf_v_s_per_rad"),
                        per_joint(d.current_loop_gain_ohm, n, "dc_motor.current_loop_gain_ohm"),
                        per_joint(d.supply_voltage_v, n, "dc_motor.supply_voltage_v") if d.saturate_voltage else None)
        self.back_emf_damping = np.zeros(shape)
        self._current_slope = np.zeros(shape)
        self.coulomb_nm = per_joint(params.coulomb_nm, n, "friction.coulomb_nm")
        self.viscous_nm_s_per_rad = per_joint(params.viscous_nm_s_per_rad, n, "friction.viscous_nm_s_per_rad")
        self.reboot()

    # ----------------------------------------------------------------------------------------- registers
    @property
    def dc_motor_arrays(self):
        """dc_motor: (R_a Ω, L H, K_b V·s/rad, β Ω, V_supply V or None when not saturated), each (n,), as
        `motor_torque` passes them to `dc_current_step` (the GA tuner's compiled rollouts take the same)."""
        if self.motor_model != "dc_motor":
            raise ConfigError("dc_motor_arrays: the motor model is ideal")
        return self._dc

    def reboot(self, index=None):
        """Reboot (all servos, or those selected by `index`): errors cleared, goal 0, watchdog re-armed, and
        torque enabled again as the driver does at start-up."""
        sel = slice(None) if index is None else index
        if index is None:
            self.torque_enabled = np.ones(self.shape, dtype=bool)
            self.goal_current_a = np.zeros(self.shape)
            self.present_current_a = np.zeros(self.shape)
            self.hardware_error = np.zeros(self.shape, dtype=np.uint8)
            self.watchdog_tripped = np.zeros(self.shape, dtype=bool)
            self.watchdog_armed = np.zeros(self.shape, dtype=bool)
            self.since_goal_s = np.zeros(self.shape)
            self.at_limit_s = np.zeros(self.shape)
            return
        for arr, value in ((self.torque_enabled, True), (self.goal_current_a, 0.0), (self.present_current_a, 0.0),
                           (self.hardware_error, 0), (self.watchdog_tripped, False), (self.watchdog_armed, False),
                           (self.since_goal_s, 0.0),
                           (self.at_limit_s, 0.0)):
            arr[sel] = value

    def set_torque_enable(self, enable: bool) -> tuple[bool, str]:
        """Torque Enable (addr 64) on every servo. Enabling re-arms a tripped watchdog; it fails while a
        shutdown error is latched (reboot first). Returns (success, message)."""
        if not enable:
            self.torque_enabled[...] = False
            self.present_current_a[...] = 0.0
            self.at_limit_s[...] = 0.0
            return True, "torque disabled"
        latched = (self.hardware_error & self.params.shutdown_mask) != 0
        if np.any(latched):
            bad = np.flatnonzero(latched.reshape(-1, self.n).any(axis=0)).tolist()
            return False, f"hardware error latched on joint index {bad}: reboot first"
        rearmed = bool(np.any(self.watchdog_tripped))
        self.watchdog_tripped[...] = False
        self.watchdog_armed[...] = False
        self.since_goal_s[...] = 0.0
        self.torque_enabled[...] = True
        return True, "torque enabled" + (", bus watchdog re-armed" if rearmed else "")

    @property
    def watchdog_register(self) -> np.ndarray:
        """Bus Watchdog as the register reads: configured value, 0 when off, -1 once tripped."""
        return np.where(self.watchdog_tripped, WATCHDOG_TRIPPED, self.bus_watchdog).astype(np.int64)

    @property
    def output_enabled(self) -> np.ndarray:
        """Servos whose motor is driven (torque on, no shutdown error latched)."""
        return self.torque_enabled & ((self.hardware_error & self.params.shutdown_mask) == 0)

    def clamp_goal(self, goal_current_a):
        """What the firmware stores for a requested goal current: clamp to ±Current Limit, LSB if quantize."""
        goal = np.clip(goal_current_a, -self.current_limit_a, self.current_limit_a)
        if self.quantize:
            goal = self.units.raw_to_current(self.units.current_to_raw(goal))
        return goal

    def write_goal_current(self, goal_current_a) -> np.ndarray:
        """Goal Current write (A, broadcast to `shape`). Refused per servo while the watchdog is tripped or
        for a non-finite value. Returns the accepted mask; accepted writes feed the watchdog."""
        goal = np.broadcast_to(np.asarray(goal_current_a, dtype=float), self.shape)
        accepted = ~self.watchdog_tripped & np.isfinite(goal)
        self.goal_current_a = np.where(accepted, self.clamp_goal(np.where(accepted, goal, 0.0)),
                                       self.goal_current_a)
        self.since_goal_s = np.where(accepted, 0.0, self.since_goal_s)
        self.watchdog_armed |= accepted
        return accepted

    # --------------------------------------------------------------------------------------------- time
    def motor_torque(self, dt_s: float, velocity_rad_s) -> np.ndarray:
        """Advance the motor by dt with q̇ held; returns the joint torque (N·m) to hold over the step.

        ideal: τ = k_t · goal (clamped) at once (seed 000). dc_motor: `dc_current_step`, τ = K_m · mean I;
        it also sets `back_emf_damping` = −K_m ∂I/∂q̇ (N·m·s/rad, shape `shape`): within the step the torque
        varies as −back_emf_damping · (q̇ − q̇_held), which the plant applies in its RK4 stages.
        """
        drive = self.output_enabled
        if self.motor_model == "ideal":
            self.present_current_a = np.where(drive, self.goal_current_a, 0.0)
            return self.torque_constant * self.present_current_a
        r, ind, kb, beta, v = self._dc
        i_end, i_mean, slope = dc_current_step(self.present_current_a, self.goal_current_a, velocity_rad_s, dt_s,
                                               r, ind, kb, beta, v, return_slope=True)
        self.present_current_a = np.where(drive, i_end, 0.0)
        self._current_slope = np.where(drive, slope, 0.0)
        self.back_emf_damping = -self.torque_constant * self._current_slope
        return self.torque_constant * np.where(drive, i_mean, 0.0)

    def follow_velocity(self, velocity_start, velocity_end) -> None:
        """dc_motor: after the plant's substep moved q̇ from the held value to its end value, move the present
        current along the same slope (the electrical state is in equilibrium within microseconds)."""
        if self.motor_model == "dc_motor":
            self.present_current_a = self.present_current_a + self._current_slope * (
                np.asarray(velocity_end) - np.asarray(velocity_start))

    def tick(self, dt_s: float) -> None:
        """Firmware timers after a period of dt: Bus Watchdog and overload detection (shutdown)."""
        if self.bus_watchdog:
            self.since_goal_s = np.where(self.watchdog_armed, self.since_goal_s + dt_s, 0.0)
            trip = self.watchdog_armed & ~self.watchdog_tripped & (self.since_goal_s >= self.watchdog_window_s - _TIME_EPS)
            if trip.any():
                self.watchdog_tripped |= trip
                self.goal_current_a = np.where(trip, 0.0, self.goal_current_a)
                if self.motor_model == "ideal":      # the ideal motor follows its goal at once
                    self.present_current_a = np.where(trip, 0.0, self.present_current_a)
        at_limit = self.output_enabled & (np.abs(self.goal_current_a) >= self.current_limit_a * (1.0 - 1e-9))
        self.at_limit_s = np.where(at_limit, self.at_limit_s + dt_s, 0.0)
        over = self.at_limit_s >= self.overload_time_s - _TIME_EPS
        if over.any():
            self.hardware_error = np.where(over, self.hardware_error | np.uint8(1 << OVERLOAD_BIT),
                                           self.hardware_error).astype(np.uint8)
            self.at_limit_s = np.where(over, 0.0, self.at_limit_s)
            if not self.params.shutdown_mask & (1 << OVERLOAD_BIT):
                return
            self.present_current_a = np.where(over, 0.0, self.present_current_a)

    # ---------------------------------------------------------------------------------------- reporting
    def report(self, position_rad, velocity_rad_s):
        """(position rad, velocity rad/s, present current A, effort N·m) as the servo reports them:
        at the servo's resolutions when `quantize`, else exact. Effort = k_t × present current."""
        current = self.present_current_a
        q, dq = np.asarray(position_rad, float), np.asarray(velocity_rad_s, float)
        if self.quantize:
            u = self.units
            q = u.raw_to_position(u.position_to_raw(q))
            dq = u.raw_to_velocity(u.velocity_to_raw(dq))
            current = u.raw_to_current(u.current_to_raw(current))
        return q, dq, current, self.torque_constant * current

    def raw_current(self, current_a):
        """A -> raw 2.69 mA units (None when the servo config has no raw units)."""
        return None if self.units is None else self.units.current_to_raw(current_a)
