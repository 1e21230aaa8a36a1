"""`omx_study table4`: seed 000 Tables III/IV and Figs. 4–8 (the five Table III gain sets on the π/4 step, 1 s,
|u| ≤ 4 N·m, 4 kHz), with the tuner's five YAMLs as more rows (--gains). Full size: the batched rollout of ten
gain sets takes well under a second."""
import json

import numpy as np
import pytest

from omx_control.cli.study import main
from omx_control.config import config_path
from omx_control.studies import table4
from omx_control.tuner import report

CRITERIA = ("iae", "ise", "itae", "itse", "ptl")
GAINS_DIR = config_path("gains", "paper_ise.yaml").parent


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return table4.run(tmp_path_factory.mktemp("table4"), gains_dir=GAINS_DIR)


def paper(result, criterion):
    return result.data[f"paper {criterion}"]


# ------------------------------------------------------------------------------------------------ Table IV
def test_table4_iae_ise_itae_itse_within_10_percent_of_the_paper_in_all_five_rows(result):
    for c in CRITERIA:
        row = paper(result, c)
        for key in ("IAE", "ISE", "ITAE", "ITSE"):
            assert row["ours"][key] == pytest.approx(report.PAPER_TABLE4[c][key], rel=0.10), (c, key)
            assert row["ratio"][key] == pytest.approx(row["ours"][key] / row["paper"][key], rel=1e-12)
    # measured (verlet rollout at 4 kHz): the worst row is ITAE's IAE, 6.2 % low
    assert paper(result, "ise")["ours"]["ISE"] == pytest.approx(0.1230, abs=2e-4)
    assert paper(result, "itae")["ratio"]["IAE"] == pytest.approx(0.938, abs=0.002)
    assert paper(result, "ptl")["ours"]["IAE"] == pytest.approx(0.3532, abs=5e-4)


def test_table4_oni_column_is_l_over_ise_ours_and_the_papers(result):
    """DESIGN §7: Table IV's ONI = its L / its ISE (828.4333 / 0.1315 = 6300); ours is computed the same way."""
    for c in CRITERIA:
        row = paper(result, c)
        assert row["ours"]["ONI"] == pytest.approx(row["ours"]["L"] / row["ours"]["ISE"], rel=1e-12)
        assert row["paper"]["ONI"] == pytest.approx(row["paper"]["L"] / row["paper"]["ISE"], rel=2e-3)


def test_table4_l_column_ranks_the_five_sets_as_the_paper_but_3_to_10x_lower(result):
    """L = ∫‖(ė, ë)‖ dt (eqs. 60/63): same ranking as Table IV (ITAE > IAE > ITSE > ISE > PTL), ratio 0.10–0.29."""
    ours = sorted(CRITERIA, key=lambda c: -paper(result, c)["ours"]["L"])
    printed = sorted(CRITERIA, key=lambda c: -paper(result, c)["paper"]["L"])
    assert ours == printed == ["itae", "iae", "itse", "ise", "ptl"]
    ratios = [paper(result, c)["ratio"]["L"] for c in CRITERIA]
    assert 0.09 < min(ratios) and max(ratios) < 0.30
    assert paper(result, "itae")["ours"]["L"] == pytest.approx(314.0, abs=1.0)


def test_table4_j0_of_table3_gains_is_far_below_the_printed_column_except_ptl(result):
    """J0 = 10⁶ Σ e_i²(1 s): the sampled loop settles the four fast sets to ~1e-9 (printed ~1e-4); PTL 0.0176
    (printed 0.0110)."""
    for c in ("iae", "ise", "itae", "itse"):
        assert paper(result, c)["ours"]["J0"] < 1e-8
    assert paper(result, "ptl")["ours"]["J0"] == pytest.approx(0.0176, abs=5e-4)


# -------------------------------------------------------------------------------- Figs. 4-8 / the findings
def test_fig8_ptl_has_no_overshoot_and_is_the_slowest(result):
    ptl = paper(result, "ptl")
    assert ptl["max_overshoot_pct"] <= table4.OVERSHOOT_ZERO_PCT
    assert ptl["slowest_settling_s"] == pytest.approx(0.461, abs=0.002)
    assert all(paper(result, c)["slowest_settling_s"] < ptl["slowest_settling_s"] - 0.15 for c in CRITERIA[:4])
    # "just one joint angle has a little undershoot": joint 2 1.5 %, joint 3 0.14 %
    assert ptl["undershoot_pct"][1] == pytest.approx(1.52, abs=0.02) and ptl["undershoot_pct"][2] < 0.2


def test_fig6_itae_has_the_largest_undershoot_and_l_but_not_the_largest_overshoot(result):
    """Seed 000: ITAE 'has the maximum overshoot and undershoot'. On this plant it has the largest undershoot
    (13.8 %, joint 2) and L, but ISE overshoots more (11.8 % vs 7.9 %): the study reports that check failing."""
    others = [c for c in CRITERIA if c != "itae"]
    itae = paper(result, "itae")
    assert itae["max_undershoot_pct"] > max(paper(result, c)["max_undershoot_pct"] for c in others)
    assert itae["max_undershoot_pct"] == pytest.approx(13.77, abs=0.05)
    assert itae["max_overshoot_pct"] == pytest.approx(7.94, abs=0.05)
    assert paper(result, "ise")["max_overshoot_pct"] == pytest.approx(11.77, abs=0.05)


def test_figs4_8_no_negative_saturation_for_iae_and_ptl_in_the_papers_dh_signs(result):
    """Seed 000 on Figs. 4 and 8: the IAE and PTL inputs never saturate negatively (every joint steps +π/4 in DH
    angles); ISE, ITAE, ITSE do (measured 0.056, 0.027, 0.062 s at −4 N·m)."""
    for c in ("iae", "ptl"):
        assert sum(paper(result, c)["negative_saturation_s"]) == 0.0
    for c, seconds in (("ise", 0.056), ("itae", 0.0267), ("itse", 0.0622)):
        assert sum(paper(result, c)["negative_saturation_s"]) == pytest.approx(seconds, abs=1e-3)
    assert max(max(paper(result, c)["peak_torque_Nm"]) for c in CRITERIA) == pytest.approx(4.0, abs=1e-12)


def test_table4_study_fails_only_the_itae_overshoot_finding(result):
    failed = [c.name for c in result.checks if not c.passed]
    assert failed == ["ITAE has the largest overshoot: ITAE minus the next largest (ISE)"]
    assert len(result.checks) == 12
    names = {f.name for f in result.files}
    assert {"table4_responses.csv", "table4.txt", "table4_figs4_8.png", "table4_tuned_vs_paper.png"} <= names


def test_gains_dir_adds_the_tuned_rows_with_the_indices_their_yaml_predicts(result):
    tuned = [name for name in result.data if name.startswith("tuned")]
    assert tuned == [f"tuned {c}" for c in CRITERIA]
    for c in CRITERIA:
        sidecar = json.loads((GAINS_DIR / f"tuned_{c}.yaml.json").read_text())
        for key in ("IAE", "ISE", "ITAE", "ITSE", "L"):          # the tuner's own rollout: same numbers
            assert result.data[f"tuned {c}"]["ours"][key] == pytest.approx(sidecar["indices"][key], rel=1e-6), (c, key)


# ----------------------------------------------------------------------------------------------------- CLI
def test_omx_study_table4_json_exits_1_with_the_table_numbers(tmp_path, capsys):
    assert main(["table4", "--json", "--no-plot", "--output-dir", str(tmp_path)]) == 1     # the ITAE finding
    doc = json.loads(capsys.readouterr().out)
    assert doc["study"] == "table4" and doc["passed"] is False
    assert set(doc["results"]) == {f"paper {c}" for c in CRITERIA}
    assert doc["results"]["paper ise"]["paper"]["ISE"] == 0.128
    assert doc["results"]["paper ise"]["ours"]["ISE"] == pytest.approx(0.1230, abs=2e-4)
    assert sum(not c["passed"] for c in doc["checks"]) == 1
    assert (tmp_path / "table4_responses.csv").is_file() and not (tmp_path / "table4_figs4_8.png").exists()
    csv = (tmp_path / "table4_responses.csv").read_text().splitlines()
    assert len(csv) == 4002 and csv[0].startswith("t_s,q1_paper_iae_rad,u1_paper_iae_Nm")


def test_omx_study_table4_bad_gains_dir_exits_2_with_one_line(tmp_path, capsys):
    assert main(["table4", "--no-plot", "--gains", str(tmp_path), "--output-dir", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no tuned_<criterion>.yaml" in err[0]
    with pytest.raises(SystemExit) as exit_info:
        main(["table4", "--rate", "-4000"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == "omx_study: error: argument --rate: expected a number > 0, got -4000"       # one line


def test_undershoot_is_the_excursion_against_the_steps_direction():
    q = np.array([[0.0, 0.0], [-0.1, 0.3], [0.5, -0.2], [1.1, -1.0], [1.0, -1.0]])       # steps +1, −1
    assert table4.undershoot_pct(q[None], [1.0, -1.0], [0.0, 0.0])[0] == pytest.approx([10.0, 30.0])
