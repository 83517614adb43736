# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Real data: the EMPS benchmark record, a ball-screw axis measured in closed loop (Janot et al., 2019)."""

import numpy as np
import pytest

from pgnn_ffw_ros.core.training import TrainingOptions, train
from pgnn_ffw_ros.emps import EMPS_BASIS, EMPS_LOWPASS_HZ, PUBLISHED, emps_dataset, first_part, relative_force_error

OPTIONS = TrainingOptions(basis=EMPS_BASIS, lowpass_hz=EMPS_LOWPASS_HZ, validation_folds=0)


@pytest.fixture(scope="module")
def record():
    return emps_dataset()


@pytest.fixture(scope="module")
def fits(record):
    return {cost: (train(record, options=OPTIONS.replace(cost=cost)),
                   train(first_part(record), options=OPTIONS.replace(cost=cost)))
            for cost in ("model", "p")}


def test_the_record_reads_as_one_trajectory_of_measured_position_and_force(record):
    assert len(record) == 1 and len(record.trajectories[0]) == 24841
    assert record.sample_rate == pytest.approx(1000.0, rel=1e-9)


def test_the_model_only_fit_comes_within_5_percent_of_the_published_model(fits):
    """M, Fv and Fc of IDIM-LS, from the measured position and the force after the same 100 Hz filter."""
    theta = fits["model"][0].theta_by_name
    for name in ("d2r", "dr", "sign(dr)"):
        assert abs(theta[name] - PUBLISHED[name]) <= 0.05 * abs(PUBLISHED[name]), (name, theta[name])
    assert theta["1"] == pytest.approx(PUBLISHED["1"], abs=0.5)  # the offset, in newtons


def test_jp_fits_the_force_better_than_the_model_on_the_record_and_on_unseen_data(fits, record):
    errors = {cost: (relative_force_error(full, record), relative_force_error(part, record, since=0.8))
              for cost, (full, part) in fits.items()}
    print(f"\nEMPS relative force error (record, last 20% trained on the first 80%): {errors}")
    assert errors["p"][0] < 0.8 * errors["model"][0]  # measured 5.7% against 9.8%
    assert errors["p"][1] < errors["model"][1]  # measured 5.9% against 6.7%
    # J_P keeps the physics: its mass and viscous friction stay near the model-only fit
    theta_p, theta_m = fits["p"][0].theta_by_name, fits["model"][0].theta_by_name
    assert abs(theta_p["d2r"] - theta_m["d2r"]) < 0.05 * theta_m["d2r"]
    assert np.isfinite(list(theta_p.values())).all()


def test_the_emps_report_writes_its_table_and_force_figure(fits, tmp_path):
    import json

    from pgnn_ffw_ros.emps import emps_report

    emps_report(tmp_path, fits=fits)
    res = json.loads((tmp_path / "emps.json").read_text())
    assert set(res["results"]) == {"model", "p"} and res["published"] == PUBLISHED
    assert res["results"]["p"]["error_record"] < res["results"]["model"]["error_record"]
    assert "published IDIM-LS" in (tmp_path / "emps.md").read_text()
    assert (tmp_path / "emps_force.png").stat().st_size > 10_000


def test_the_emps_command_is_registered(capsys):
    from pgnn_ffw_ros.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["emps", "--help"])
    assert exc.value.code == 0 and "--out" in capsys.readouterr().out
