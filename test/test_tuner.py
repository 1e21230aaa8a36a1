"""The GA gain tuner `omx_tuner` (issue 8): seed 000 §IV.B, Tables III/IV, on the driver's plant.

Small populations and generations here; the paper's settings (100 × 90 × 5) run in bench/bench_tuner.py.
"""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers.service import call_service
from omx_control import laws, metrics
from omx_control.config import config_path
from omx_control.model import load_robot
from omx_control.tuner import ga, report
from omx_control.tuner.cli import main as tuner_main
from omx_control.tuner.rollout import INDEX_NAMES, FastRollout, StepTask, plant_rollout
from omx_sim_driver.servo import ServoBank, ideal_joint_torque, load_servo_params

ROBOT = load_robot("omx_x")
CRITERIA = ("iae", "ise", "itae", "itse", "ptl")
PAPER = {c: report.paper_gains(c) for c in CRITERIA}          # seed 000 Table III
KP = np.array([PAPER[c][0] for c in CRITERIA])
KD = np.array([PAPER[c][1] for c in CRITERIA])
TASK = StepTask()                                             # π/4 step, 1 s, 4 kHz, |u| <= 4 N·m
BIN = Path(sys.executable).parent
COLUMNS = ("IAE", "ISE", "ITAE", "ITSE", "L", "ONI", "J0")


@pytest.fixture(scope="module")
def rk4_reference():
    """20 kHz RK4 reference: the driver's Plant (RK4, 5 substeps per 4 kHz period, torque held over the period)
    with the controller's numpy law, Table III gains, indices by omx_control.metrics."""
    return plant_rollout(TASK, KP, KD, substeps=5).indices


# ------------------------------------------------------------------------------------- one implementation
@pytest.mark.parametrize("law", ["pdgc", "pd_desired_gravity", "pd"])
def test_compiled_set_point_law_equals_the_nodes_numpy_law_bit_for_bit(law):
    """DESIGN 'one implementation': laws.set_point_torque_lanes (the rollout kernel's law) gives the torques of
    laws.saturate(laws.LAWS[law](...)) (what omx_controller calls) bit for bit, seed 000 eq. 54 / seed 001 /
    seed 002 eq. 2 at a set point (θ̇d = θ̈d = 0), saturated at ±4 N·m."""
    rng = np.random.default_rng(3)
    count = 37
    q = rng.uniform(-1.2, 1.2, (count, 4))
    dq = rng.uniform(-3, 3, (count, 4))
    kp = rng.uniform(1, 80, (count, 4))
    kd = rng.uniform(0.01, 4, (count, 4))
    qd = np.array([0.3, -0.7, 0.2, -0.5])
    zero = np.zeros_like(q)
    expected = laws.saturate(laws.LAWS[law](ROBOT, q, dq, qd, zero, zero, kp, kd), 4.0)
    gravity = ROBOT.gravity(q if law == "pdgc" else np.broadcast_to(qd, q.shape))
    out = np.empty((4, count + 3))
    lanes = lambda a: np.ascontiguousarray(np.pad(a.T, ((0, 0), (0, 3))))   # (n, L), 3 unused lanes
    laws.set_point_torque_lanes(laws.SET_POINT_LAWS[law], lanes(gravity), lanes(q), lanes(dq), qd, lanes(kp),
                                lanes(kd), np.full(4, 4.0), out, count)
    assert np.array_equal(out[:, :count].T, expected)
    assert np.abs(expected).max() == 4.0           # some samples saturate


@pytest.mark.parametrize("quantize", [False, True])
def test_servo_ideal_joint_torque_equals_servobank_clamp_and_motor(quantize):
    """omx_sim_driver.servo.ideal_joint_torque = ServoBank.clamp_goal + ideal motor_torque (Current Limit
    1193 × 2.69 mA = 3.209 A, k_t 1.78 N·m/A, 2.69 mA LSB with quantize)."""
    bank = ServoBank(load_servo_params("xm430_w350"), (4,), quantize=quantize)
    for goal in np.linspace(-4.0, 4.0, 97):
        bank.write_goal_current(np.full(4, goal))
        expected = bank.motor_torque(2.5e-4, np.zeros(4))
        got = ideal_joint_torque(goal, 1.78, bank.current_limit_a[0], 2.69e-3, quantize)
        assert got == expected[0]
    assert ideal_joint_torque(10.0, 1.78, bank.current_limit_a[0], 2.69e-3, quantize) == pytest.approx(
        1.78 * (3.209 if not quantize else 1193 * 2.69e-3), rel=1e-3)


def test_kernel_indices_equal_metrics_performance_indices_on_its_own_samples():
    """DESIGN §7 / seed 000 Table II: the kernel's running sums are metrics.performance_indices(t, e, de=−θ̇)
    (trapezoid, ë = np.gradient(ė)) of the samples it produced, to 1e-9 relative."""
    run = FastRollout(TASK)(KP, KD, record=True)
    got = metrics.performance_indices(run.t, TASK.goal - run.q, de=-run.dq)
    for key in COLUMNS:
        assert run.indices[key] == pytest.approx(got[key], rel=1e-9, abs=1e-15), key


# ------------------------------------------------------------------------------------------------ accuracy
@pytest.mark.parametrize("integrator", ["verlet", "heun"])
def test_table4_indices_within_half_percent_of_20khz_rk4_for_the_five_table3_sets(rk4_reference, integrator):
    """Issue 8 acceptance: the tuner's indices (one step per 4 kHz period) within 0.5 % of the 20 kHz RK4
    reference for the five Table III sets; measured: heun ≤ 0.03 %, verlet ≤ 0.15 % (J0), ≤ 0.04 % others."""
    got = FastRollout(TASK, integrator=integrator)(KP, KD).indices
    for key in COLUMNS:
        assert got[key] == pytest.approx(rk4_reference[key], rel=5e-3), key
    cost = {c: got[ga.CRITERIA[c]][i] + got["J0"][i] for i, c in enumerate(CRITERIA)}
    ref = {c: rk4_reference[ga.CRITERIA[c]][i] + rk4_reference["J0"][i] for i, c in enumerate(CRITERIA)}
    for c in CRITERIA:
        assert cost[c] == pytest.approx(ref[c], rel=1e-3), c


def test_table4_integral_indices_of_table3_gains_within_10_percent_of_the_paper(rk4_reference):
    """Seed 000 Table IV columns IAE, ISE, ITAE, ITSE for the Table III rows on this plant (PARAMETERS.md:
    within about ±6 %); the PTL row's ITAE is 2 % high."""
    for i, c in enumerate(CRITERIA):
        for key in ("IAE", "ISE", "ITAE", "ITSE"):
            assert rk4_reference[key][i] == pytest.approx(report.PAPER_TABLE4[c][key], rel=0.10), (c, key)


def test_fast_engine_matches_the_plant_engine_with_a_payload_mismatch():
    """--payload: the plant carries 0.1 kg at the end effector, the controller's G(θ) stays nominal; the fused
    kernel agrees with Plant(payload_kg=0.1) + numpy law (RK4 at 4 kHz) within 0.5 %, and the payload costs."""
    from dataclasses import replace
    task = replace(TASK, payload_kg=0.1, duration_s=0.5)
    fast = FastRollout(task, integrator="heun")(KP[:2], KD[:2]).indices
    ref = plant_rollout(task, KP[:2], KD[:2], substeps=1).indices
    nominal = FastRollout(replace(task, payload_kg=0.0))(KP[:2], KD[:2]).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE", "J0"):
        assert fast[key] == pytest.approx(ref[key], rel=5e-3), key
    assert np.all(fast["J0"] > 10 * nominal["J0"])       # gravity of the payload uncompensated: offset at t_f


# ---------------------------------------------------------------------------------------------------- GA
def test_cluster_of_two_worker_processes_gives_the_local_runs_gains_and_cost():
    """Issue 8 scale-out (`--cluster local:2`, tuner/cluster.py): the population's rollouts on a Dask LocalCluster
    of 2 worker processes (one thread each) give the local run's costs bit for bit, so the same seed gives the same
    gains, cost and history; the early abort runs on the workers too. The cost function's evaluations agree on
    a 40-arm population to the bit, with and without abort thresholds."""
    pytest.importorskip("distributed", reason="the cluster extra: pip install '.[cluster]'")
    from dataclasses import replace
    from omx_control.tuner.cluster import ClusterEvaluator
    from omx_control.tuner.rollout import make_evaluator
    settings = ga.TuningSettings(criterion="itae", population=16, generations=4, seed=7)
    task = StepTask(duration_s=0.3)
    local = ga.tune(task, settings)
    remote = ga.tune(task, replace(settings, cluster="local:2"))
    assert remote.cost == local.cost and remote.history == local.history
    assert np.array_equal(remote.kp, local.kp) and np.array_equal(remote.kd, local.kd)
    assert remote.evaluations == local.evaluations and remote.aborted == local.aborted
    rng = np.random.default_rng(1)
    kp, kd = rng.uniform(5, 40, (40, 4)), rng.uniform(0.1, 2.5, (40, 4))
    on_cluster, here = ClusterEvaluator(task, "local:2"), make_evaluator(task)
    assert on_cluster.slots == 2
    for above in (None, np.full(40, 0.02)):
        a = on_cluster(kp, kd, abort_index="ITAE", abort_above=above).indices
        b = here(kp, kd, abort_index="ITAE", abort_above=above).indices if above is not None else here(kp, kd).indices
        for name in ("IAE", "ISE", "ITAE", "ITSE", "L", "J0"):
            assert np.array_equal(a[name], b[name]), name
    assert np.any(a["aborted"])


def test_cluster_address_errors_are_one_line_exit_2():
    """`omx_tuner --cluster` with a bad local:N or an address nobody listens on: one line, exit 2. Dask retries a
    refused connection for its connect timeout (30 s by default): 2 s here, through Dask's own configuration, which
    the error line reports."""
    pytest.importorskip("distributed")
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    for address, words in (("local:x", "expected local:N"), ("tcp://127.0.0.1:9", "cannot reach the scheduler")):
        start = time.monotonic()
        out = subprocess.run([sys.executable, "-m", "omx_control.tuner.cli", "--criterion", "ise", "--population",
                              "4", "--generations", "1", "--quiet", "--cluster", address, "--output",
                              "/tmp/never_written.yaml"], capture_output=True, text=True, timeout=120, env=env)
        lines = [l for l in out.stderr.splitlines() if l.strip()]
        assert out.returncode == 2 and len(lines) == 1 and words in lines[0], out.stderr
        print(f"{address}: exit 2 after {time.monotonic() - start:.1f} s: {lines[0]}")


def test_ga_same_seed_gives_the_same_gains_and_cost_and_early_abort_changes_nothing():
    """Issue 8: same seed → same gains and cost; the early abort (offspring that cannot survive) is exact."""
    settings = ga.TuningSettings(criterion="itae", population=16, generations=5, seed=7)
    task = StepTask(duration_s=0.5)
    a = ga.tune(task, settings)
    b = ga.tune(task, settings)
    from dataclasses import replace
    c = ga.tune(task, replace(settings, early_abort=False))
    assert a.cost == b.cost == c.cost
    assert np.array_equal(a.kp, b.kp) and np.array_equal(a.kd, c.kd)
    assert a.generation == 5 and a.history == sorted(a.history, reverse=True)
    assert np.all(a.kp >= ga.DEFAULT_BOUNDS_KP[0]) and np.all(a.kd <= ga.DEFAULT_BOUNDS_KD[1])
    other = ga.tune(task, replace(settings, seed=8))
    assert other.cost != a.cost


def test_five_gas_side_by_side_give_each_ones_own_run_bit_for_bit():
    """Issue 8, `omx_tuner --all`: the five criteria tuned side by side (`ga.tune_many`, one kernel call per
    generation for the five populations, each arm's early abort on its own GA's criterion) give every GA's gains,
    cost, history and counters of its own `ga.tune` run exactly."""
    from dataclasses import replace
    task = StepTask(duration_s=0.5)
    every = [ga.TuningSettings(criterion=c, population=20, generations=8, seed=5) for c in ga.CRITERIA]
    together = ga.tune_many(task, every)
    for settings, side in zip(every, together):
        alone = ga.tune(task, settings)
        assert side.cost == alone.cost and side.history == alone.history, settings.criterion
        assert np.array_equal(side.kp, alone.kp) and np.array_equal(side.kd, alone.kd)
        assert (side.evaluations, side.aborted, side.unstable) == (alone.evaluations, alone.aborted, alone.unstable)
        assert side.side_by_side == 5 and alone.side_by_side == 1 and side.generation == 8
    assert sum(r.aborted for r in together) == 3          # the per-arm abort ran (ptl's: this seed)
    with pytest.raises(ValueError, match="population"):
        ga.tune_many(task, [every[0], replace(every[1], population=24)])


def test_each_arm_stops_early_on_its_own_criterion():
    """rollout._chunk's per-arm abort (abort_codes): arms of one call watching different indices stop exactly
    as they do alone, and an arm watching nothing runs to t_f."""
    fast = FastRollout(StepTask(duration_s=0.4))
    free = fast(KP, KD).indices
    watch = ["IAE", "ISE", None, "L", "ITAE"]
    above = np.array([0.5 * free[w][i] if w else 0.0 for i, w in enumerate(watch)])
    mixed = fast(KP, KD, abort_index=watch, abort_above=above).indices
    assert mixed["aborted"].tolist() == [True, True, False, True, True]
    for i, w in enumerate(watch):
        one = fast(KP[i:i + 1], KD[i:i + 1], abort_index=w, abort_above=above[i:i + 1]).indices
        assert all(one[k][0] == mixed[k][i] for k in INDEX_NAMES), w
    assert all(mixed[k][2] == free[k][2] for k in INDEX_NAMES)
    with pytest.raises(ValueError, match="not one of"):
        fast(KP, KD, abort_index=["IAE", "XX", None, "L", "ITAE"], abort_above=above)


@pytest.mark.parametrize("algorithm", ["de", "cmaes"])
def test_de_and_cmaes_are_seeded_and_stay_inside_the_bounds(algorithm):
    """--algorithm de|cmaes (pymoo DE, CMAES): same seed → same result; gains inside the default bounds."""
    settings = ga.TuningSettings(criterion="ise", population=12, generations=3, seed=4, algorithm=algorithm)
    task = StepTask(duration_s=0.3)
    a, b = ga.tune(task, settings), ga.tune(task, settings)
    assert a.cost == b.cost and np.array_equal(a.kp, b.kp) and math.isfinite(a.cost)
    assert np.all((a.kp >= ga.DEFAULT_BOUNDS_KP[0]) & (a.kp <= ga.DEFAULT_BOUNDS_KP[1]))
    assert np.all((a.kd >= ga.DEFAULT_BOUNDS_KD[0]) & (a.kd <= ga.DEFAULT_BOUNDS_KD[1]))


def test_default_bounds_contain_every_table3_gain():
    """Issue 8: the documented default bounds contain every Table III gain."""
    assert ga.DEFAULT_BOUNDS_KP[0] < KP.min() and KP.max() < ga.DEFAULT_BOUNDS_KP[1]
    assert ga.DEFAULT_BOUNDS_KD[0] < KD.min() and KD.max() < ga.DEFAULT_BOUNDS_KD[1]


def test_table3_ise_row_cost_is_beaten_by_a_short_ga_run():
    """Issue 8 acceptance (ISE row, reduced budget 60 × 40): tuned ISE + J0 ≤ the Table III ISE gains' cost on
    the same plant (0.12299 here; the paper's own GA is the anchor)."""
    paper_cost = FastRollout(TASK)(*[g[None] for g in PAPER["ise"]]).indices
    paper_cost = paper_cost["ISE"][0] + paper_cost["J0"][0]
    result = ga.tune(TASK, ga.TuningSettings(criterion="ise", population=60, generations=40, seed=0))
    assert result.cost <= paper_cost
    print(f"ISE + J0: tuned {result.cost:.6f} vs Table III {paper_cost:.6f}")


def test_robust_cost_is_the_worst_payload_scenario():
    """--payload 0 0.1: the cost is the maximum over the scenarios (the controller's model stays nominal)."""
    settings = ga.TuningSettings(criterion="ise", payloads=(0.0, 0.1))
    fn = ga.CostFunction(StepTask(duration_s=0.5), settings)
    cost, per, _ = fn.evaluate(KP, KD)
    assert per.shape == (2, 5)
    assert np.array_equal(cost, per.max(axis=0))
    assert np.all(per[1, :4] > per[0, :4])     # the four fast sets settle off target with 0.1 kg uncompensated


# ---------------------------------------------------------------------------------------------------- CLI
def test_cli_writes_a_params_file_header_and_sidecar(tmp_path, capsys):
    """DESIGN §5 gain YAML (`/**/pdgc_controller:` → ros__parameters kp, kd), a comment header with criterion,
    cost and every §7 index, and FILE.json with the same figures; re-simulating its gains gives its indices."""
    out = tmp_path / "ise.yaml"
    code = tuner_main(["--criterion", "ise", "--population", "12", "--generations", "3", "--duration", "0.5",
                       "--output", str(out), "--quiet"])
    assert code == 0
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert any("criterion ise" in line for line in header)
    assert any("IAE" in line and "ONI" in line and "J0" in line for line in header)
    assert any("seed 0" in line and "population 12" in line for line in header)
    data = yaml.safe_load(text)
    assert list(data) == ["/**/pdgc_controller"]
    params = data["/**/pdgc_controller"]["ros__parameters"]
    kp, kd = report.read_gains(out)
    assert len(params["kp"]) == len(params["kd"]) == 4
    record = json.loads((tmp_path / "ise.yaml.json").read_text())
    assert record["interrupted"] is False and record["generation"] == 3
    again = FastRollout(StepTask(duration_s=0.5))(kp[None], kd[None]).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE", "J0"):
        assert again[key][0] == record["indices"][key], key      # the YAML's gains are the ones reported
    assert record["paper_table3"]["cost"] > 0
    assert "Table III gains" in capsys.readouterr().out


def test_cli_dc_motor_with_auto_substeps_runs_the_fast_kernel_and_reports_both(tmp_path):
    """`--motor-model dc_motor` (`--substeps` auto: steps of <= 50 µs, 5 at 4 kHz; 1 for the ideal motor, 20 for
    dc_motor at 1 kHz): the header and the sidecar name the motor and the steps a period, and the reported indices
    are the fast kernel's for that task (the plant engine's within 1e-4)."""
    from omx_control.tuner.rollout import auto_substeps
    assert [auto_substeps("ideal", 4000.0), auto_substeps("dc_motor", 4000.0), auto_substeps("dc_motor", 1000.0),
            auto_substeps("dc_motor", 3000.0), auto_substeps("dc_motor", 100.0)] == [1, 5, 20, 7, 100]
    out = tmp_path / "ise_dc.yaml"
    code = tuner_main(["--criterion", "ise", "--population", "8", "--generations", "2", "--duration", "0.3",
                       "--motor-model", "dc_motor", "--output", str(out), "--quiet"])
    assert code == 0
    header = [line for line in out.read_text().splitlines() if line.startswith("#")]
    assert any("motor dc_motor" in line and "(5 step(s) a period)" in line for line in header), header
    record = json.loads((tmp_path / "ise_dc.yaml.json").read_text())
    assert record["plant"]["motor_model"] == "dc_motor" and record["plant"]["substeps"] == 5
    kp, kd = report.read_gains(out)
    task = StepTask(duration_s=0.3, motor_model="dc_motor", substeps=5)
    again = FastRollout(task)(kp[None], kd[None]).indices
    plant = plant_rollout(task, kp[None], kd[None]).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert again[key][0] == record["indices"][key], key
        assert plant[key][0] == pytest.approx(record["indices"][key], rel=1e-4), key


@pytest.mark.parametrize("argv", [["--criterion", "xyz"], ["--criterion", "ise", "--population", "2"],
                                  ["--criterion", "ise", "--bounds-kd", "1", "0.5"], ["--rate", "100"],
                                  ["--criterion", "ise", "--law", "pid"], ["--criterion", "ise", "--rate", "-4"],
                                  ["--criterion", "ise", "--output", "/proc/no/such/dir/x.yaml"],
                                  ["--criterion", "ise", "--robot", "no_such_robot"],
                                  ["--criterion", "ise", "--substeps", "-1"]])
def test_cli_bad_arguments_give_one_stderr_line_and_exit_2(argv):
    """DESIGN §3: bad arguments → one clear line on stderr, exit 2."""
    proc = subprocess.run([str(BIN / "omx_tuner"), *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omx_tuner: error:"), proc.stderr
    assert "Traceback" not in proc.stderr


def _sigterm_after_progress(argv, lines):
    """omx_tuner ARGV, SIGTERM once `lines` progress lines are out: (those lines, stdout, stderr); asserts exit
    130."""
    proc = subprocess.Popen([str(BIN / "omx_tuner"), *argv], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    try:
        first = [proc.stderr.readline() for _ in range(lines)]
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    return first, out, err


def test_cli_sigterm_writes_the_best_so_far_marked_interrupted_and_exits_130(tmp_path):
    """Issue 8: Ctrl-C / SIGTERM → best so far written (marked interrupted, with its generation), exit 130."""
    out = tmp_path / "itae.yaml"
    (first,), _, err = _sigterm_after_progress(["--criterion", "itae", "--population", "16", "--generations",
                                                "100000", "--duration", "0.2", "--output", str(out)], 1)
    assert "gen" in first, first
    assert "Traceback" not in err
    record = json.loads((tmp_path / "itae.yaml.json").read_text())
    assert record["interrupted"] is True and record["generation"] >= 1
    assert "INTERRUPTED after generation" in out.read_text()
    report.read_gains(out)


def test_cli_all_sigterm_writes_every_criterions_best_so_far_and_exits_130(tmp_path):
    """Issue 8, --all (five GAs side by side): SIGTERM → each criterion's best so far written, marked interrupted
    at the generation reached, exit 130, no table."""
    lines, out, err = _sigterm_after_progress(["--all", "--population", "12", "--generations", "100000",
                                                "--duration", "0.2", "--output-dir", str(tmp_path), "--no-plot"], 5)
    assert all("gen   1/" in line for line in lines), lines     # generation 1 of each of the five
    assert "Traceback" not in err and "interrupted (iae after generation" in err
    assert "criterion gains" not in out                       # no Table IV-like table for an interrupted run
    for criterion in ga.CRITERIA:
        record = json.loads((tmp_path / f"tuned_{criterion}.yaml.json").read_text())
        assert record["interrupted"] is True and record["generation"] >= 1, criterion
        assert record["ga"]["side_by_side"] == 5
        report.read_gains(tmp_path / f"tuned_{criterion}.yaml")


def _get_gains(probe, names=("kp", "kd", "control_law")):
    from rcl_interfaces.srv import GetParameters
    client = probe.node.create_client(GetParameters, "/pdgc_controller/get_parameters")
    assert client.wait_for_service(timeout_sec=60.0)
    values = call_service(client, GetParameters.Request(names=list(names)), probe.wait_until, timeout_s=4.0).values
    probe.node.destroy_client(client)
    return np.array(values[0].double_array_value), np.array(values[1].double_array_value), values[2].string_value


def test_tuned_yaml_loads_into_omx_controller_and_apply_sets_new_gains(tmp_path, launch, probe):
    """Round trip into the node: `omx_controller --ros-args --params-file FILE` takes the tuned kp, kd; then
    `omx_tuner ... --apply` loads another result through the node's parameter service (issue 8 'tuner node')."""
    out = tmp_path / "ise.yaml"
    assert tuner_main(["--criterion", "ise", "--population", "8", "--generations", "2", "--duration", "0.3",
                       "--output", str(out), "--quiet"]) == 0
    kp, kd = report.read_gains(out)
    ctl = launch("omx_controller", "--ros-args", "--params-file", str(out))
    got_kp, got_kd, law = _get_gains(probe)
    assert np.array_equal(got_kp, kp) and np.array_equal(got_kd, kd)
    assert law == "pdgc"
    second = tmp_path / "itae.yaml"
    proc = subprocess.run([str(BIN / "omx_tuner"), "--criterion", "itae", "--population", "8", "--generations",
                           "2", "--duration", "0.3", "--seed", "3", "--output", str(second), "--quiet",
                           "--apply"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "applied to /pdgc_controller" in proc.stdout
    kp2, kd2 = report.read_gains(second)
    got_kp, got_kd, _ = _get_gains(probe)
    assert np.allclose(got_kp, kp2, rtol=1e-6) and np.allclose(got_kd, kd2, rtol=1e-6)
    assert not np.allclose(got_kp, kp)
    assert ctl.stop() == 0


def test_apply_refuses_table3_ptl_gains_at_1khz():
    """DESIGN §6: sampled at 1 kHz the PTL gains diverge (ρ 6.3 at q = 0); --apply checks with
    omx_control.stability at the start, middle and goal poses and refuses with the reason."""
    from dataclasses import replace

    from omx_control.tuner.apply import check_gains
    stable, why = check_gains(replace(TASK, rate_hz=1000.0), *PAPER["ptl"], 1000.0)
    assert not stable and "UNSTABLE" in why and "start pose" in why
    stable, why = check_gains(TASK, *PAPER["ptl"], 4000.0)
    assert stable, why


def test_tuned_ise_yaml_on_driver_and_controller_gives_the_predicted_indices_within_2_percent(launch):
    """Issue 8 consistency: config/gains/tuned_ise.yaml (omx_tuner --all at the paper's settings) run through
    omx_driver (lockstep, 4 kHz, ideal motor) + omx_controller gives IAE, ISE, ITAE, ITSE within 2 % of the
    figures the tuner predicted in its sidecar (t in [t0, t0 + 1] s from the last sample at rest)."""
    from conftest import REPO, Probe
    from sensor_msgs.msg import JointState

    from omx_control.ros.runtime import LATCHED_QOS, joint_state, stamp_to_ns
    path = REPO / "config" / "gains" / "tuned_ise.yaml"
    predicted = json.loads(path.with_name(path.name + ".json").read_text())["indices"]
    names = list(ROBOT.joint_names)
    for attempt in range(3):      # a probe that dropped samples measured nothing: run again
        probe = Probe("tuner_loop_probe", executor="events")
        try:
            states = probe.collect("joint_states", JointState, 200000)
            goal_pub = probe.node.create_publisher(JointState, "goal", LATCHED_QOS)
            driver = launch("omx_driver", "--ros-args", "-p", "rate:=4000", "-p", "mode:=lockstep",
                            "-p", "motor_model:=ideal", "-p", "command_timeout:=2.0")
            assert probe.wait_until(lambda: len(states) > 0, 60.0), driver.stderr
            controller = launch("omx_controller", "--ros-args", "--params-file", str(path))
            assert probe.wait_for_subscribers(goal_pub, timeout=60.0), controller.stderr
            goal_pub.publish(joint_state(names, 0, position=TASK.goal))
            now = lambda: stamp_to_ns(states[-1].header.stamp) * 1e-9
            assert probe.wait_until(lambda: np.abs(np.array(states[-1].position)).max() > 1e-6, 60.0)
            t_start = now()
            assert probe.wait_until(lambda: now() >= t_start + 1.2, 120.0), controller.stderr[-2000:]
            assert controller.stop() == 0 and driver.stop() == 0
        finally:
            probe.close()
        by_stamp = {stamp_to_ns(m.header.stamp): m for m in list(states)}
        msgs = [by_stamp[k] for k in sorted(by_stamp)]
        t = np.array([stamp_to_ns(m.header.stamp) * 1e-9 for m in msgs])
        q = np.array([m.position for m in msgs])
        dq = np.array([m.velocity for m in msgs])
        moving = np.flatnonzero(np.abs(q).max(axis=1) > 1e-9)
        t0 = t[moving[0] - 1]
        window = (t >= t0) & (t <= t0 + 1.0 + 1e-9)
        if np.diff(t[window]).max() < 1.5 / TASK.rate_hz and t[moving[0]] - t0 < 1.5 / TASK.rate_hz:
            break
    else:
        pytest.fail("the probe dropped joint_states samples in 3 runs: no indices to compare")
    got = metrics.performance_indices(t, TASK.goal - q, de=-dq, t0=t0, tf=t0 + 1.0 + 1e-9)
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert got[key] == pytest.approx(predicted[key], rel=0.02), (key, got[key], predicted[key])
    print("tuned ISE on the nodes:", {k: round(float(got[k]), 5) for k in ("IAE", "ISE", "ITAE", "ITSE")},
          "predicted:", {k: round(predicted[k], 5) for k in ("IAE", "ISE", "ITAE", "ITSE")})


STOP_TASK = StepTask(q0=(0.0, 0.0, -0.7, 0.0))   # joint3's goal −1.485 rad, 0.015 rad inside its −1.5 rad stop


@pytest.mark.parametrize("integrator", ["verlet", "heun"])
def test_fast_engine_holds_a_joint_on_its_stop_like_the_plant(integrator):
    """Joint limits (omx_sim_driver.plant: inelastic stop; a joint resting on a stop and pushed outward is held, the
    free joints follow B_ff θ̈_f = (τ − C θ̇ − G)_f): from q0 = (0, 0, −0.7, 0) the ISE, ITAE and ITSE sets overshoot
    joint3 onto its −1.5 rad stop. The fast kernel (`_hold_at_stops`, decided per 4 kHz sample) agrees with the
    Plant (RK4 at 20 kHz, decided per substep): indices within 0.5 % (measured 0.25 / 0.37 / 0.30 %), θ within
    5e-3 rad (2.0-2.5e-3), joint3 on its stop for 148 / 227 / 164 samples in the plant, 151 / 230 / 167 here.
    Clamping alone (the kernel before) gave 35 / 83 / 34 samples, 0.07 / 0.05 / 0.08 rad and 6.2 / 1.5 / 8.4 %."""
    sets = [CRITERIA.index(c) for c in ("ise", "itae", "itse")]
    ref = plant_rollout(STOP_TASK, KP[sets], KD[sets], substeps=5, record=True)
    got = FastRollout(STOP_TASK, integrator=integrator)(KP[sets], KD[sets], record=True)
    at_stop = lambda r: np.count_nonzero(r.q[:, :, 2] <= ROBOT.lower[2], axis=1)      # noqa: E731
    assert at_stop(ref).tolist() == [148, 227, 164]
    assert np.abs(at_stop(got) - at_stop(ref)).max() <= 5
    assert np.abs(got.q - ref.q).max() < 5e-3
    for key in ("IAE", "ISE", "ITAE", "ITSE", "L"):
        assert got.indices[key] == pytest.approx(ref.indices[key], rel=5e-3), key


def test_a_held_lane_leaves_the_other_lanes_of_its_chunk_alone():
    """The held set is per lane (the free mask of `_dyn._solve_spd`) and freed after each period: the five Table III
    sets from STOP_TASK's q0 in one chunk (ISE, ITAE and ITSE reach joint3's stop, IAE and PTL do not) give bit for
    bit the indices and samples of five separate runs."""
    fast = FastRollout(STOP_TASK, threads=1)
    together = fast(KP, KD, record=True)
    for j in range(len(CRITERIA)):
        alone = fast(KP[j:j + 1], KD[j:j + 1], record=True)
        assert np.array_equal(alone.q[0], together.q[j]), CRITERIA[j]
        for key in ("IAE", "ISE", "ITAE", "ITSE", "L", "J0"):
            assert alone.indices[key][0] == together.indices[key][j], (CRITERIA[j], key)
    reached = np.any(together.q[:, :, 2] <= ROBOT.lower[2], axis=1)
    assert reached.tolist() == [False, True, True, True, False]


DC_TASK = StepTask(motor_model="dc_motor")


def test_fast_engine_dc_motor_matches_the_plant_engine_and_converges_with_substeps():
    """`--motor-model dc_motor` on the fast kernel: seed 001 eq. (1) L İ + R_a I + K_b q̇ = u with the current loop
    eq. (33) and the 12 V rail, by `servo.dc_step` per joint and integration step as ServoBank.motor_torque /
    follow_velocity give it to the Plant. Table III sets, 4 kHz:
    - one step a period (the realtime driver's auto at 4 kHz) equals the plant engine at one RK4 step a period: integral
      indices within 1e-4 (measured 7e-6), L within 1 % (0.57 %);
    - with substeps = 5 both are converged: the fast kernel within 0.5 % of the Plant at 20 RK4 steps a period
      (80 kHz) on IAE..ITSE and L (measured 2e-6 and 3.2e-4); at one step a period L is 5 % high (the back-EMF
      damping of the voltage-saturated motor, K_t K_b / R_a = 0.80 N·m·s/rad, is stiff on the wrist joint);
    - the electrical dynamics cost the paper's gains 44-48 % more ISE than the ideal motor (18 % for PTL)."""
    from dataclasses import replace
    converged = plant_rollout(DC_TASK, KP, KD, substeps=20).indices
    one = FastRollout(DC_TASK)(KP, KD).indices
    plant_one = plant_rollout(DC_TASK, KP, KD).indices
    five = FastRollout(replace(DC_TASK, substeps=5))(KP, KD).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert one[key] == pytest.approx(plant_one[key], rel=1e-4), key
        assert five[key] == pytest.approx(converged[key], rel=5e-3), key
    assert one["L"] == pytest.approx(plant_one["L"], rel=1e-2)
    assert five["L"] == pytest.approx(converged["L"], rel=5e-3)
    assert np.all(one["L"] / converged["L"] > 1.04)
    ideal = FastRollout(TASK)(KP, KD).indices
    assert (converged["ISE"] / ideal["ISE"]) == pytest.approx([1.443, 1.454, 1.445, 1.477, 1.183], abs=5e-3)


def test_substeps_one_is_the_ideal_kernel_and_more_substeps_converge():
    """StepTask.substeps (`--substeps`): 1 is the one step a period of the accuracy test above; 5 steps of the ideal
    motor agree with the Plant at 20 kHz within 1e-4 (measured 1.2e-5) on IAE..ITSE and L; 0 or 101 are refused."""
    from dataclasses import replace
    from omx_control.tuner.rollout import check_task
    five = FastRollout(replace(TASK, substeps=5))(KP, KD).indices
    ref = plant_rollout(TASK, KP, KD, substeps=5).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE", "L"):
        assert five[key] == pytest.approx(ref[key], rel=1e-4), key
    for bad in (0, 101, 1.5):
        with pytest.raises(ValueError, match="substeps must be a whole number 1..100"):
            check_task(replace(TASK, substeps=bad))


@pytest.mark.parametrize("delay", [1, 2])
def test_command_delay_in_the_fast_kernel_matches_the_plant_engine(delay):
    """`--delay D` (StepTask.delay_periods): the command of sample k acts over period k + D, the law's holding
    torque at q0 before the first one (the loop under ros2_control acts one period late). The fused kernel equals
    the plant engine (Plant, RK4 at 20 kHz, the numpy law, a queue of D commands) within 0.5 % on the five Table III
    sets at 4 kHz (measured 0.04 % at D = 2 on the ISE set); the delay costs (ISE 0.1230 -> 0.1236 -> 0.1246), and
    D = 0 is the kernel without a queue."""
    from dataclasses import replace
    task = replace(TASK, delay_periods=delay)
    fast = FastRollout(task)(KP, KD).indices
    ref = plant_rollout(task, KP, KD, substeps=5).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert fast[key] == pytest.approx(ref[key], rel=5e-3), key
    none = FastRollout(TASK)(KP, KD).indices
    assert np.all(fast["ISE"] > none["ISE"])
    assert fast["ISE"][1] == pytest.approx({1: 0.12362, 2: 0.12457}[delay], rel=1e-3)


def test_command_delay_is_refused_outside_0_to_10_whole_periods():
    from dataclasses import replace
    from omx_control.tuner.rollout import check_task
    for bad in (-1, 11, 0.5):
        with pytest.raises(ValueError, match="delay must be a whole number of periods"):
            check_task(replace(TASK, delay_periods=bad))


def test_population_sample_rate_check_with_delay_equals_stability_loop_spectral_radius():
    """With --delay D the GA's constraint is the controller's check with commands D periods late
    (stability.loop_spectral_radius(delay=D), the augmented loop of stability.delayed_loop): equal to 1e-12 at
    100 Hz, D = 1 (ROBOTIS' ros2_control rate), where every Table III set is unstable."""
    from omx_control import stability
    from omx_control.tuner.constraints import SampledLoopCheck
    from dataclasses import replace
    task = replace(TASK, rate_hz=100.0, delay_periods=1)
    check = SampledLoopCheck(task)
    kps, kds = np.vstack([KP, 0.05 * KP]), np.vstack([KD, 0.02 * KD])
    got = check.radius(kps, kds)
    for i, (kp, kd) in enumerate(zip(kps, kds)):
        ref = max(stability.loop_spectral_radius(ROBOT, q, kp, kd, 1e-2, delay=1) for q in check.poses)
        assert got[i] == pytest.approx(ref, rel=1e-12, abs=1e-12)
    assert np.all(got[:5] > 1.0)


def test_stable_everywhere_constraint_is_the_max_over_the_step_and_the_workspace_grid():
    """--stable-everywhere: the constraint is max ρ over the step's poses and a 9³ grid of joints 2-4 over their
    limits (joint 1 at 0: it changes neither B nor ∂G/∂q), the grid evaluated for the sets that pass on the step:
    equal to stability.loop_spectral_radius over those poses (1e-12) at 100 Hz with one period of delay; the shipped
    tuned_ise_100hz.yaml passes there, a set stable only along the step does not."""
    from omx_control import stability
    from omx_control.tuner.constraints import SampledLoopCheck, workspace_poses
    from dataclasses import replace
    task = replace(TASK, rate_hz=100.0, delay_periods=1)
    everywhere, step_only = SampledLoopCheck(task, everywhere=True), SampledLoopCheck(task)
    shipped = report.read_gains(config_path("gains", "tuned_ise_100hz.yaml"))
    # a --delay 1 tune without the grid (kp scaled by 0.9 from it: ρ 0.997 along the step, 1.41 elsewhere)
    along = (0.9 * np.array([0.7645, 4.4463, 0.0809, 0.1613]), np.array([0.0644, 0.0726, 0.0489, 0.0104]))
    kps, kds = np.vstack([shipped[0], along[0], KP[0]]), np.vstack([shipped[1], along[1], KD[0]])
    got, step = everywhere.radius(kps, kds), step_only.radius(kps, kds)
    poses = np.vstack([everywhere.poses, workspace_poses(ROBOT)])
    assert len(poses) == 5 + 729
    for i in range(2):
        ref = stability.loop_spectral_radius(ROBOT, poses, kps[i], kds[i], 1e-2, delay=1).max()
        assert got[i] == pytest.approx(ref, rel=1e-12)
    assert got[0] < 1.0 and step[1] < 1.0 <= got[1]
    assert got[2] == step[2] > 1.0                               # Table III: fails on the step, grid not needed


def test_population_sample_rate_check_equals_stability_loop_spectral_radius():
    """The GA's constraint (tuner.constraints) is omx_control.stability.loop_spectral_radius (the controller's
    check, delay 0) at the step's poses, for a population at once: equal to 1e-12."""
    from omx_control import stability
    from omx_control.tuner.constraints import SampledLoopCheck
    from dataclasses import replace
    task = replace(TASK, rate_hz=1000.0)
    check = SampledLoopCheck(task)
    got = check.radius(KP, KD)
    for i in range(len(KP)):
        ref = max(stability.loop_spectral_radius(ROBOT, q, KP[i], KD[i], 1e-3) for q in check.poses)
        assert got[i] == pytest.approx(ref, rel=1e-12, abs=1e-12)
    # DESIGN §6 / stability docstring: at 1 kHz only the IAE and ITAE sets are stable at q = 0
    assert list(got < 1.0) == [True, False, True, False, False]


def test_gains_tuned_at_1khz_pass_the_controllers_check_at_every_pose_of_the_step():
    """Issue 8 '--rate 1000': tuned gains pass omx_control.stability.check_sample_rate at 1 kHz at the start,
    the goal and between (short GA run), and settle the step within 1e-3 rad by 1 s."""
    from dataclasses import replace

    from omx_control import stability
    task = replace(TASK, rate_hz=1000.0)
    result = ga.tune(task, ga.TuningSettings(criterion="ise", population=30, generations=12, seed=2))
    assert result.unstable > 0                  # the constraint did refuse gain sets
    for s in np.linspace(0.0, 1.0, 9):
        check = stability.check_sample_rate(ROBOT, s * task.goal, result.kp, result.kd, 1000.0)
        assert check.stable, check.message()
    run = FastRollout(task)(result.kp[None], result.kd[None], record=True)
    assert np.abs(task.goal - run.q[0, -1]).max() < 1e-3


def test_quantize_models_the_drivers_reports_and_current_lsb_like_the_plant_engine():
    """--quantize = the driver's `quantize`: the controller sees positions in 4096 pulses/rev and velocities
    in 0.229 rpm (ServoBank.report), goal currents in 2.69 mA. Table III sets: IAE, ISE, ITAE, ITSE within
    0.5 % of the driver's Plant (RK4 at 20 kHz) fed the same reports; the quantized L differs from the exact one
    by 7-40 % (ë by differences of 0.024 rad/s steps)."""
    from dataclasses import replace
    task = replace(TASK, quantize=True)
    ref = plant_rollout(task, KP, KD, substeps=5).indices
    got = FastRollout(task)(KP, KD).indices
    for key in ("IAE", "ISE", "ITAE", "ITSE"):
        assert got[key] == pytest.approx(ref[key], rel=5e-3), key
    exact = FastRollout(TASK)(KP, KD).indices
    assert np.all(np.abs(got["L"] / exact["L"] - 1) > 0.05)
