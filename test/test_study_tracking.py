"""`omx_study tracking`: seed 002 §4 (Figs. 1–3) — PD (eq. 2), PD + feedforward (eq. 5) and modified PD +
feedforward (eq. 7) tracking a 900 mm line at 1 m/s on the 2-DOF direct-drive robot (chen2003), without and with a
1 kg end load, the raised PD gains against 20 N·m; the same laws on the OM-X along seed 000's 4-5-6-7 move."""
import json

import numpy as np
import pytest

from omx_control.cli.study import main
from omx_control.model import load_robot
from omx_control.studies import tracking

CHEN = load_robot("chen2003")


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return tracking.run(tmp_path_factory.mktemp("tracking"))


def chen(result, key):
    return result.data["chen2003"][key]


# ------------------------------------------------------------------------------------------------ the line
def test_line_is_900_mm_at_1_m_s_with_4567_ramps_from_rest_to_rest():
    line = tracking.LineMove(tracking.LINE_START, tracking.LINE_END)
    assert line.length == pytest.approx(0.9, abs=1e-15) and line.duration == pytest.approx(1.4)
    t = np.linspace(0.0, line.duration, 14001)
    s, ds, dds = line.path(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(0.9, abs=1e-12)
    assert ds[0] == 0.0 and ds[-1] == pytest.approx(0.0, abs=1e-12) and ds.max() == pytest.approx(1.0, abs=1e-12)
    cruise = (t >= 0.5) & (t <= 0.9)
    assert np.all(np.abs(ds[cruise] - 1.0) < 1e-12)                         # 1 m/s between the ramps
    assert np.gradient(s, t) == pytest.approx(ds, abs=1e-6)                # ṡ, s̈ are the derivatives of s
    assert np.gradient(ds, t) == pytest.approx(dds, abs=1e-3)
    assert np.abs(dds).max() == pytest.approx(35.0 / 16.0 / 0.5, rel=1e-6)   # 4-5-6-7 peak: 4.375 m/s²


def test_joint_reference_follows_the_line_through_the_models_ik_and_fk():
    """θd from `RobotModel.ik`; θ̇d = θ'(s) ṡ, θ̈d = θ''(s) ṡ² + θ'(s) s̈ agree with differentiating θd in time."""
    line = tracking.LineMove(tracking.LINE_START, tracking.LINE_END)
    t = np.arange(1401) / 1000.0
    qd, dqd, ddqd = line.joint_reference(CHEN, t)
    position, _ = CHEN.fk(qd)
    assert position == pytest.approx(line.point(line.path(t)[0]), abs=1e-12)
    assert np.all(CHEN.to_chain(qd)[:, 1] > 0)                             # elbow 'up' all along
    assert dqd == pytest.approx(np.gradient(qd, t, axis=0), abs=2e-5)
    assert ddqd[1:-1] == pytest.approx(np.gradient(dqd, t, axis=0)[1:-1], abs=2e-3)
    assert np.abs(dqd).max() == pytest.approx(1.48, abs=0.01)              # rad/s
    # the unloaded line needs 16.6 N·m on joint 1 (D11 θ̈1 mostly), the loaded one 19.2: near the 20 N·m limit
    assert np.abs(CHEN.inverse_dynamics(qd, dqd, ddqd)).max() == pytest.approx(16.64, abs=0.02)
    assert np.abs(CHEN.with_payload(1.0).inverse_dynamics(qd, dqd, ddqd)).max() == pytest.approx(19.19, abs=0.02)


# ---------------------------------------------------------------------------------------------- Figs. 1-2
def test_seed002_figs1_2_pd_feedforward_tracks_best_and_pd_worst_with_and_without_load(result):
    for tag in ("none", "1 kg"):
        pd = max(chen(result, f"pd, load {tag}")["peak_error_rad"])
        ff = max(chen(result, f"pd_feedforward, load {tag}")["peak_error_rad"])
        mod = max(chen(result, f"pd_feedforward_desired, load {tag}")["peak_error_rad"])
        assert ff < mod < pd, tag
        assert mod - ff < 1e-6                                              # eq. 7 ≈ eq. 5 along a tracked line
    assert chen(result, "pd, load none")["peak_error_rad"] == pytest.approx([4.764e-3, 0.950e-3], abs=5e-6)
    assert chen(result, "pd_feedforward, load none")["peak_error_rad"][0] == pytest.approx(1.57e-5, abs=1e-6)
    assert chen(result, "pd_feedforward, load 1 kg")["peak_error_rad"] == pytest.approx([0.740e-3, 0.982e-3],
                                                                                         abs=5e-6)


def test_seed002_1kg_load_raises_pd_error_less_than_2x_but_the_feedforward_errors_far_more(result):
    """The paper: errors grow 'but by a small amount'. PD: 1.16×. PD+FF: its unloaded error is only the sampling's
    (16 µrad), so the unmodelled 1 kg multiplies it 62× — the study reports those two checks failing."""
    def ratio(name):
        return max(chen(result, f"{name}, load 1 kg")["peak_error_rad"]) / max(
            chen(result, f"{name}, load none")["peak_error_rad"])
    assert ratio("pd") == pytest.approx(1.163, abs=0.005)
    assert ratio("pd_feedforward") == pytest.approx(62.5, abs=1.0)
    assert ratio("pd_feedforward_desired") == pytest.approx(62.5, abs=1.0)


def test_seed002_fig3_raised_pd_gains_against_the_20_nm_limit(result):
    """kp = 3300, kv = 250: PD's torque approaches the inverse dynamics (16.6 / 19.2 N·m); it passes 20 N·m with
    the 1 kg load only (20.07 N·m for 16 ms), not without (17.29)."""
    free = chen(result, "pd raised gains, load none")
    loaded = chen(result, "pd raised gains, load 1 kg")
    assert max(free["peak_law_torque_Nm"]) == pytest.approx(17.29, abs=0.02)
    assert max(loaded["peak_law_torque_Nm"]) == pytest.approx(20.07, abs=0.02)
    assert loaded["time_above_20Nm_s"][0] == pytest.approx(0.016, abs=0.002) and free["time_above_20Nm_s"] == [0, 0]
    # higher gains, smaller PD error (Theorem 1: the ball shrinks)
    assert max(free["peak_error_rad"]) < max(chen(result, "pd, load none")["peak_error_rad"])


def test_tracking_study_checks_and_files(result):
    failed = sorted(c.name for c in result.checks if not c.passed)
    assert failed == sorted([
        "1 kg load raises the peak |e| of PD+FF (eq. 5) by less than 2x: loaded / unloaded",
        "1 kg load raises the peak |e| of mod. PD+FF (eq. 7) by less than 2x: loaded / unloaded",
        "Fig. 3: PD with kp = 3300, kv = 250 (no load) computes more than 20 N·m somewhere: peak |tau|"])
    assert len(result.checks) == 9 and not result.passed
    names = {f.name for f in result.files}
    assert {"tracking_chen2003.csv", "tracking_fig1_errors.png", "tracking_fig2_errors.png",
            "tracking_fig3_torques.png", "tracking_omx.png"} <= names
    assert result.data["assumptions"]["line_start_m"] == [0.8, -0.45]


# ------------------------------------------------------------------------------------------------- OM-X
def test_omx_4567_move_feedforward_laws_track_and_pd_sags_under_gravity(result):
    """Seed 000's move, Table III ISE gains: PD has no gravity term (error ≈ K_p⁻¹ G at rest: 21 mrad); eq. 5 / 7
    track to a few µrad; the unknown 0.1 kg payload leaves them ≈ 9.7 mrad behind at rest."""
    omx = result.data["omx_x"]
    assert max(omx["pd, payload 0 kg"]["final_error_rad"], key=abs) == pytest.approx(-0.02112, abs=5e-5)
    for name in ("pd_feedforward", "pd_feedforward_desired"):
        assert max(omx[f"{name}, payload 0 kg"]["peak_error_rad"]) < 1e-5
        assert max(np.abs(omx[f"{name}, payload 0.1 kg"]["final_error_rad"])) == pytest.approx(9.7e-3, abs=0.1e-3)
    assert max(omx["pd, payload 0.1 kg"]["peak_error_rad"]) == pytest.approx(0.03753, abs=5e-5)
    assert all(sum(v["time_at_limit_s"]) == 0.0 for v in omx.values())     # within ±4 N·m throughout


# ----------------------------------------------------------------------------------------------------- CLI
def test_omx_study_tracking_json_reduced_size(tmp_path, capsys):
    code = main(["tracking", "--json", "--no-plot", "--rate", "500", "--move-duration", "1",
                 "--output-dir", str(tmp_path)])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and doc["study"] == "tracking" and doc["passed"] is False
    assert {"assumptions", "chen2003", "omx_x"} == set(doc["results"])
    assert doc["results"]["assumptions"]["rate_hz"] == 500.0
    assert len(doc["results"]["chen2003"]) == 8 and len(doc["results"]["omx_x"]) == 6
    assert (tmp_path / "tracking_chen2003.csv").is_file() and not (tmp_path / "tracking_omx.png").exists()
