"""Performance indices of seed 000 (Tables II and IV) and per-joint step-response figures.

Arrays in, numbers out. Time t is (N,) s (increasing, not necessarily uniform: bag stamps);
signals are (..., N, n): leading batch axes (a GA population of rollouts), then samples, then
joints. The error is e = θd − θ (rad), ė = θ̇d − θ̇ (rad/s), ë (rad/s²). Integrals use the
trapezoidal rule over the samples with t0 <= t <= tf; "summed over joints" is Σ_i inside the
integral, as in Table II.

Indices (seed 000 Table II/IV, with τ = t − t0 so that a bag's absolute stamps give the paper's
t ∈ [0, 1]):
  IAE  = ∫ Σ|e_i| dt          ISE  = ∫ Σ e_i² dt
  ITAE = ∫ τ Σ|e_i| dt        ITSE = ∫ τ Σ e_i² dt
  L    = ∫ ‖(ė, ë)‖ dt = ∫ sqrt(Σ ė_i² + Σ ë_i²) dt  — the phase-trajectory length of eq. 60/63:
         the state is x = (e, ė) (eq. 66), its velocity f_c = ẋ = (ė, ë) (eq. 67–68).
  L_de = ∫ sqrt(Σ ė_i²) dt   — the expression printed in Table III's footnote.
  ONI  = L / ISE
  J0   = 10⁶ Σ e_i²(tf)      (Table III footnote *)

Which L, and why: the footnote equates ∫ sqrt(Σ ė²) dt with ∫ sqrt(f_cᵀ f_c) dt, which only holds
if f_c were ė alone; by eqs. 66–68 f_c = (ė, ë). Table IV's values (L = 620 for the ISE gains after
the π/4 step) are far above anything ∫‖ė‖ can give (about the angle travelled: 2.3 rad for the
ISE gains simulated at 4 kHz), so Table IV was computed with ë in it: `L` follows eqs. 60/63 and
DESIGN §7; `L_de` is kept for reference. Simulated at 4 kHz with ė = −θ̇ measured and ë by finite
differences, `L` ranks the five Table III gain sets exactly as Table IV does
(ITAE > IAE > ITSE > ISE > PTL: 314, 172, 148, 101, 40) but is 3–10× below the printed values,
which depend on how ë was differentiated in the paper's Simscape run (not stated); compare L
between gain sets, not with the table's absolute numbers.

ONI: eq. 59 defines r_on = L / r(x) with r = ‖x‖, but every row of Table IV satisfies
ONI = L / ISE to the table's 4–5 digits (e.g. ISE row 619.8830 / 4843.8 = 0.12797 vs ISE 0.1280;
PTL row 397.0680 / 2419.4 = 0.16412 vs 0.1641), so `ONI` reproduces the table's convention.
"""
from __future__ import annotations

import numpy as np

J0_WEIGHT = 1.0e6
"""ρ of seed 000 §IV.B: J0 = ρ Σ e_i²(tf)."""


def _window(t, *signals, t0=None, tf=None):
    """Restrict t (N,) and signals (..., N, n) to t0 <= t <= tf."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time must be a 1-D array of >= 2 samples, got shape {t.shape}")
    lo = t[0] if t0 is None else t0
    hi = t[-1] if tf is None else tf
    keep = (t >= lo) & (t <= hi)
    if np.count_nonzero(keep) < 2:
        raise ValueError(f"fewer than 2 samples in the window [{lo}, {hi}] s")
    out = [np.asarray(s, dtype=float)[..., keep, :] if s is not None else None for s in signals]
    return (t[keep], lo, *out)


def _integrate(y, t):
    """∫ y dt along the last axis (trapezoidal rule)."""
    return np.trapezoid(y, t, axis=-1)


def derivative(t, x):
    """dx/dt of x (..., N, n) sampled at t (N,) (second-order finite differences)."""
    return np.gradient(np.asarray(x, dtype=float), np.asarray(t, dtype=float), axis=-2)


def integral_indices(t, e, t0=None, tf=None):
    """IAE, ISE, ITAE, ITSE of seed 000 Table II over [t0, tf]: dict of floats or (...) arrays."""
    t, t0, e = _window(t, e, t0=t0, tf=tf)
    tau = t - t0
    abs_sum = np.abs(e).sum(axis=-1)
    sq_sum = (e * e).sum(axis=-1)
    return {
        "IAE": _integrate(abs_sum, t),
        "ISE": _integrate(sq_sum, t),
        "ITAE": _integrate(tau * abs_sum, t),
        "ITSE": _integrate(tau * sq_sum, t),
    }


def phase_trajectory_length(t, de, dde, t0=None, tf=None):
    """L = ∫ sqrt(Σ ė_i² + Σ ë_i²) dt: length of the error's phase trajectory x = (e, ė),
    seed 000 eqs. 60, 63, 66–68 (the `L_tf` column of Table IV)."""
    t, _, de, dde = _window(t, de, dde, t0=t0, tf=tf)
    return _integrate(np.sqrt((de * de).sum(axis=-1) + (dde * dde).sum(axis=-1)), t)


def error_path_length(t, de, t0=None, tf=None):
    """∫ sqrt(Σ ė_i²) dt: the formula printed in seed 000 Table III footnote ** (see module doc)."""
    t, _, de = _window(t, de, t0=t0, tf=tf)
    return _integrate(np.sqrt((de * de).sum(axis=-1)), t)


def terminal_cost(e_final):
    """J0 = 10⁶ Σ e_i²(tf), seed 000 Table III footnote *; e_final (..., n) rad."""
    e_final = np.asarray(e_final, dtype=float)
    return J0_WEIGHT * (e_final * e_final).sum(axis=-1)


def performance_indices(t, e, de=None, dde=None, t0=None, tf=None):
    """All seed 000 Table IV columns: IAE, ISE, ITAE, ITSE, L, ONI, J0 (and L_de, see module doc).

    t (N,) s; e (..., N, n) rad; de (..., N, n) rad/s and dde (..., N, n) rad/s², computed from
    the samples by finite differences when not given (pass the measured ė = θ̇d − θ̇ when you
    have it). J0 uses the last sample in the window as e(tf).
    """
    t_all = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if de is None:
        de = derivative(t_all, e)
    if dde is None:
        dde = derivative(t_all, de)
    indices = integral_indices(t_all, e, t0=t0, tf=tf)
    tw, _, ew = _window(t_all, e, t0=t0, tf=tf)
    indices["L"] = phase_trajectory_length(t_all, de, dde, t0=t0, tf=tf)
    indices["L_de"] = error_path_length(t_all, de, t0=t0, tf=tf)
    indices["ONI"] = indices["L"] / indices["ISE"]
    indices["J0"] = terminal_cost(ew[..., -1, :])
    return indices


def _first_time(t, condition):
    """Time of the first sample where condition (..., N, n) holds along axis −2; nan if none."""
    hit = condition.any(axis=-2)
    index = np.argmax(condition, axis=-2)
    return np.where(hit, t[index], np.nan)


def step_response(t, q, q_final, q_initial=None, t0=None, tf=None, band=0.02):
    """Per-joint step figures of a response q (..., N, n) rad to the set point q_final (n,) rad.

    Returns a dict of (..., n) arrays:
      overshoot_pct      max excursion beyond q_final in the step's direction, % of |step|;
      rise_time          10 % -> 90 % of the step (s), nan if 90 % is never reached;
      settling_time      from t0 until q stays within band·|step| of q_final (s; 2 % default),
                         nan if it is outside the band at tf;
      steady_state_error q_final − q(tf) (rad).
    q_initial defaults to q at t0. Joints with a zero step get nan for the relative figures.
    """
    t, t0, q = _window(t, q, t0=t0, tf=tf)
    q_final = np.asarray(q_final, dtype=float)
    q_initial = q[..., 0, :] if q_initial is None else np.asarray(q_initial, dtype=float)
    step = q_final - q_initial
    size = np.abs(step)
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.sign(step)
        progress = direction[..., None, :] * (q - q_initial[..., None, :])  # rad towards goal
        beyond = (progress - size[..., None, :]).max(axis=-2)
        overshoot = np.where(size > 0, 100.0 * np.maximum(beyond, 0.0) / size, np.nan)
        t10 = _first_time(t, progress >= 0.1 * size[..., None, :])
        t90 = _first_time(t, progress >= 0.9 * size[..., None, :])
        rise = np.where(size > 0, t90 - t10, np.nan)
        outside = np.abs(q - q_final[..., None, :]) > band * size[..., None, :]
        # index of the last sample outside the band; settled from the next sample on
        last_out = outside.shape[-2] - 1 - np.argmax(outside[..., ::-1, :], axis=-2)
        never_out = ~outside.any(axis=-2)
        settled_index = np.where(never_out, 0, last_out + 1)
        settled = settled_index < t.size
        settling = np.where(settled & (size > 0), t[np.minimum(settled_index, t.size - 1)] - t0,
                            np.nan)
    return {
        "overshoot_pct": overshoot,
        "rise_time": rise,
        "settling_time": settling,
        "steady_state_error": q_final - q[..., -1, :],
    }


def torque_usage(t, u, torque_limit, t0=None, tf=None, tolerance=1e-9):
    """Per-joint peak |u| (N·m) and time spent at the saturation limit (s) of torques u (..., N, n).

    A sample counts as saturated when |u| >= torque_limit·(1 − tolerance); the time is the
    integral of that indicator (trapezoidal, like the indices).
    """
    t, _, u = _window(t, u, t0=t0, tf=tf)
    limit = np.asarray(torque_limit, dtype=float)
    saturated = (np.abs(u) >= limit * (1.0 - tolerance)).astype(float)
    return {
        "peak_torque": np.abs(u).max(axis=-2),
        "saturation_time": _integrate(np.moveaxis(saturated, -1, -2), t),
    }
