# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""`pgnn-ffw reproduce --quick`: every table, figure and JSON section is written and consistent."""

import json
import sys

import numpy as np
import pytest
from background import command_result

from pgnn_ffw_ros.study import FAMILIES, HARD_METHODS, INSIDE_METHODS, METHODS, PROFILE_COSTS, SPRINGS

pytestmark = pytest.mark.slow


# The quick study on a smaller scenario, in the session's background (test/background.py).
STUDY = """
import sys
from pgnn_ffw_ros.study import StudyScenario, run_study
run_study(sys.argv[1], seeds=1, quick=True, scenario=StudyScenario(n_references=3, sample_rate=500.0))
"""
BACKGROUND_COMMANDS = {"study_run": lambda out: [sys.executable, "-c", STUDY, out]}


study_run = command_result("study_run")


@pytest.fixture(scope="module")
def study(study_run):
    assert study_run.returncode == 0, study_run.output()
    out = study_run.out
    return out, (out / "report.md").read_text(), json.loads((out / "results.json").read_text())


def test_every_figure_is_written(study):
    out, _, res = study
    assert res["figures"] == ["fig3_friction.png", "fig4_feedforward.png", "lambda_sweep.png", "theta_profile.png",
                              "inside_x.png", "hard_case.png", "projection_families.png"]
    for name in res["figures"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_report_has_every_method_of_each_study(study):
    _, report, res = study
    assert list(res["summary"]) == [m.key for m in METHODS]
    assert list(res["inside_x"]["summary"]) == [m.key for m in INSIDE_METHODS]
    assert list(res["hard_case"]["summary"]) == [str(SPRINGS[0])]  # quick: the first spring only
    assert list(res["hard_case"]["summary"][str(SPRINGS[0])]) == [m.key for m in HARD_METHODS]
    for m in METHODS + HARD_METHODS:
        assert m.label in report


def test_the_numbers_are_those_of_the_runs(study):
    _, _, res = study
    # the model-only θ is the closed-form least squares: reported θ and deviation agree
    model = res["summary"]["model"]
    assert model["theta_rel_dev_from_model"] == [0.0]
    hard = res["hard_case"]["summary"][str(SPRINGS[0])]
    a = np.array([SPRINGS[0], 1.0, 5.0])
    for entry in hard.values():
        theta = np.array(entry["theta_mean"])
        assert entry["theta_coef_error"][0] == pytest.approx((np.abs(theta - a) / a).tolist(), rel=1e-12)
    for run in res["hard_case"]["runs"]:
        assert run["stiffness"] == SPRINGS[0] and run["dataset"] == "inside"


def test_the_theta_profile_is_reported_for_each_cost(study):
    _, report, res = study
    profiles = res["theta_profile"]
    assert [(p["cost"], p["lam"]) for p in profiles] == [(c, lam) for c, lam, _ in PROFILE_COSTS]
    theta_model = res["summary"]["model"]["theta_seed0"]
    for p in profiles:
        assert p["center"] == pytest.approx(theta_model, rel=1e-12)
        assert np.array(p["losses"]).shape == (3, len(p["offsets"]))
        assert np.all(np.array(p["losses"]) >= np.array(p["floors"]))
        np.testing.assert_allclose(p["rise"], np.array(p["losses"]) / p["center_loss"], rtol=1e-12)
    assert "its profile" in report and "J_P (λ=0.01) | d2r |" in report


def test_the_projection_study_covers_every_family_and_filter(study):
    _, report, res = study
    proj = res["projection_families"]
    assert list(proj) == list(FAMILIES)
    for family, methods in proj.items():
        assert list(methods) == ["model", "p", "ls", "pinf"], family
        for key in ("model", "pinf"):  # no network, or one that is always projected: Π₂ changes nothing
            assert methods[key]["projected"] == pytest.approx(methods[key]["unprojected"], rel=1e-9)
        for e in methods.values():  # auto is one of the two
            assert e["auto"] in (pytest.approx(e["projected"]), pytest.approx(e["unprojected"])) or \
                min(e["projected"], e["unprojected"]) <= e["auto"] <= max(e["projected"], e["unprojected"])
    assert "Projection at inference across reference families" in report


def test_the_defaults_study_reports_every_setting_and_lam_auto_on_the_one_trajectory_of_emps(study):
    _, report, res = study
    table, verdicts = res["defaults"]["table"], res["defaults"]["verdicts"]
    assert len(table) == 5 and len(verdicts) == 4
    lam_auto = next(label for label in table if label.endswith("λ auto"))
    emps = table[lam_auto]["emps"]  # one trajectory: λ from a split in time, and a held-out error
    assert "failed" not in emps and emps["held-out error"] > 0 and len(emps["λ chosen"]) == 1
    assert all("failed" not in cell for cells in table.values() for cell in cells.values())
    assert "Candidate defaults" in report


def test_the_defaults_rule_qualifies_only_never_much_worse_and_sometimes_better():
    from pgnn_ffw_ros.study.definitions import DEFAULT_DATASETS
    from pgnn_ffw_ros.study.statistics import DEFAULT_SETTINGS, defaults_summary

    def runs_for(key, similar):
        out = []
        for ds, ks in DEFAULT_DATASETS:
            ev = ({"held_out": {"relative_projected": similar, "relative_auto": similar}} if ds == "emps" else
                  {ref: {"relative_projected": similar, "relative_auto": similar} for ref in ("similar", "dissimilar")})
            out.append({"key": key, "dataset": ds, "stiffness": ks, "lam": 0.01, "theta": [ks, 1.0, 5.0],
                        "eval": ev})
        return out

    errors = {"current": 1.0, "no_r": 1.05, "region_auto": 0.5, "lam_auto": 1.2}
    runs = [r for key, e in errors.items() for r in runs_for(key, e)]
    verdicts = defaults_summary(runs)["verdicts"]
    by_key = {key: verdicts[label] for key, _, label in DEFAULT_SETTINGS[1:]}
    assert not by_key["current"]["qualifies"]  # the same training: nothing better
    assert not by_key["no_r"]["qualifies"]  # 5% worse, never better
    assert by_key["region_auto"]["qualifies"]
    assert not by_key["lam_auto"]["qualifies"] and by_key["lam_auto"]["worst_ratio"] == pytest.approx(1.2)


def test_each_family_of_references_has_the_shape_it_is_named_for():
    from pgnn_ffw_ros.core.errors import ReferenceProfileError
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.study.families import family_dataset

    fs = 1000.0
    for family in FAMILIES:
        ds = family_dataset(family, StribeckPlant(), n=4, seed=3, sample_rate=fs)
        assert len(ds.trajectories) == 4
        for tr in ds.trajectories:
            v = np.diff(tr.r) * fs
            assert np.all(np.isfinite(tr.f)) and abs(v[0]) < 1e-9 and abs(v[-1]) < 1e-9, family  # rest at both ends
            moving = np.abs(v) > 1e-6
            starts = np.flatnonzero(moving[1:] & ~moving[:-1])  # rest → motion
            if family == "one_directional":
                assert np.all(v >= -1e-9) or np.all(v <= 1e-9)
                assert starts.size == 1
            elif family == "with_rests":
                assert starts.size == 3  # three moves, each from rest
            elif family == "back_and_forth":
                assert abs(tr.r[-1] - tr.r[0]) < 1e-9 and v.max() > 0 > v.min()
            elif family == "sinusoidal":
                assert abs(tr.r[-1]) < 1e-9 and tr.r.min() >= -1e-12
    moves = family_dataset("one_directional", StribeckPlant(), n=8).trajectories
    directions = {np.sign(t.r[-1] - t.r[0]) for t in moves}
    assert directions == {-1.0, 1.0}  # the direction is drawn per reference
    with pytest.raises(ReferenceProfileError, match="sinusoidal"):
        family_dataset("zigzag", StribeckPlant(), n=1)
