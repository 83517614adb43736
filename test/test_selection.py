# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Choices made from the data: the network's inputs, the region's coordinates, λ, and projection at inference."""

import dataclasses
import json

import numpy as np
import pytest

from pgnn_ffw_ros.cli import main
from pgnn_ffw_ros.core.data import Dataset, Trajectory, write_dataset
from pgnn_ffw_ros.core.errors import TrainingConfigError
from pgnn_ffw_ros.core.model_file import load_model, save_model
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.references import back_and_forth
from pgnn_ffw_ros.core.selection import (LAMBDA_GRID, NETWORK_DROP_RATIO, PROJECTION_GAIN, TIME_SPLIT,
                                         direction_groups, network_drop_due, network_gain_warning, trajectory_folds,
                                         what_was_trained)
from pgnn_ffw_ros.core.training import TrainingOptions, train

QUICK = dict(lbfgs_iterations=40)


def _dataset(plant, moves=((0.3, 0.4), (0.5, 0.8), (0.4, 0.6), (0.25, 0.3)), fs=200.0):
    trajs = []
    for j, (p, v) in enumerate(moves):
        r = back_and_forth(p, v, 2.0, 20.0, 300.0, fs, dwell=0.05)
        trajs.append(Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs)))
    return Dataset(trajs, fs, source="small")


def test_a_network_on_dr_alone_ignores_an_offset_of_r(small_dataset, tmp_path):
    model = train(small_dataset, options=TrainingOptions(network_inputs=("dr",), **QUICK))
    save_model(model, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    assert back.network_input_names == ("dr",)  # recorded, so inference uses the same inputs
    r = small_dataset.trajectories[1].r
    a, b = back(r, project_network_output=False), back(r + 3.7, project_network_output=False)
    np.testing.assert_allclose(b.f_C, a.f_C, rtol=0, atol=1e-9)  # dr of r + c differs by round-off only
    np.testing.assert_allclose(b.f_M - a.f_M, 3.7 * back.theta[0], rtol=0, atol=1e-9)


def test_network_inputs_must_be_signals_of_the_basis():
    with pytest.raises(TrainingConfigError, match=r"network_inputs \['d3r'\] are not signals of the basis"):
        TrainingOptions(network_inputs=("dr", "d3r"))


def test_region_auto_bounds_velocity_for_friction_and_position_too_for_cogging():
    friction = train(_dataset(StribeckPlant()), options=TrainingOptions(region="auto", **QUICK))
    record = friction.metadata["selection"]["region"]
    assert record["chosen"] == ["dr"] and friction.metadata["training"]["region"].startswith("dr=")
    assert record["scores"]["dr"] > 20 * max(record["scores"]["r"], record["scores"]["d2r"])
    cogging = train(_dataset(StribeckPlant(cogging_amplitude=0.5, cogging_period=0.2)),
                    options=TrainingOptions(region="auto", **QUICK))
    assert {"r", "dr"} <= set(cogging.metadata["selection"]["region"]["chosen"])


def test_region_auto_with_nothing_to_bound_trains_without_the_penalty_and_says_so(tmp_path, capsys):
    linear = _dataset(StribeckPlant(stribeck_damping=1.0))
    model = train(linear, options=TrainingOptions(region="auto", **QUICK))
    record = model.metadata["selection"]["region"]
    assert record["chosen"] == [] and "without the outside-region penalty" in record["note"]
    assert "region" not in model.metadata["training"] and model.metadata["options"]["region"] is None
    # Exact to round-off with and without the network: nothing to warn of.
    assert not any("network does not lower" in w for w in model.metadata.get("warnings", []))
    write_dataset(linear, tmp_path / "linear.csv")
    assert main(["train", "--dataset", str(tmp_path / "linear.csv"), "--out", str(tmp_path / "m.safetensors"),
                 "--region", "auto", "--lbfgs-iterations", "20"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "without the outside-region penalty" in err[0]


def test_lam_auto_chooses_by_the_one_standard_error_rule_and_records_the_sweep(tmp_path, capsys):
    data = _dataset(StribeckPlant())
    model = train(data, options=TrainingOptions(lam="auto", **QUICK))
    sweep = model.metadata["selection"]["lam"]
    mean, se = np.array(sweep["mean_error"]), np.array(sweep["standard_error"])
    best = int(np.argmin(mean))
    within = [lam for lam, m in zip(LAMBDA_GRID, mean) if m <= mean[best] + se[best]]
    assert model.lam == sweep["chosen"] == max(within) and sweep["folds"] == 4 and "one-standard-error" in sweep["rule"]
    assert model.metadata["projection"]["method"].startswith("the lam auto folds at the chosen λ")
    write_dataset(data, tmp_path / "d.csv")
    assert main(["train", "--dataset", str(tmp_path / "d.csv"), "--out", str(tmp_path / "m.safetensors"), "--json",
                 "--lam", "auto", "--lbfgs-iterations", "20"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert isinstance(summary["lam"], float) and summary["lam"] == summary["selection"]["lam"]["chosen"]


def test_projection_auto_follows_the_recommendation_recorded_at_training(tmp_path):
    model = train(_dataset(StribeckPlant()), options=TrainingOptions(**QUICK))
    rec = model.metadata["projection"]
    assert rec["project"] == all(q <= PROJECTION_GAIN for q in rec["fold_ratios"]) and rec["folds"] == 2
    save_model(model, tmp_path / "m.safetensors")
    back = load_model(tmp_path / "m.safetensors")
    r = _dataset(StribeckPlant()).trajectories[2].r
    auto = back(r, project_network_output="auto").f
    np.testing.assert_array_equal(auto, back(r, project_network_output=rec["project"]).f)
    pinf = train(_dataset(StribeckPlant()), options=TrainingOptions(cost="pinf", **QUICK))
    assert pinf.projects("auto") and pinf.projects(False)
    rec = pinf.metadata["projection"]  # projected by construction: only that error, beside the model alone's
    assert rec["project"] is True and rec["folds"] == 2 and "error_unprojected" not in rec
    assert rec["error_projected"] == pytest.approx(np.mean(rec["fold_errors"]), rel=1e-12)
    assert rec["error_projected"] < rec["error_model_only"]  # 0.026 against 0.036 (measured)
    assert load_model(save_model(pinf, tmp_path / "pinf.safetensors")).metadata["projection"] == rec


@pytest.mark.parametrize("fold_errors, project", [
    ([(1.0, 0.5), (1.0, 0.85)], True),     # projected clearly lower in every fold
    ([(5.0, 4.0), (0.1, 0.3)], False),     # one fold whose model went wrong both ways: the mean would project
    ([(1.0, 0.5), (1.0, 0.95)], False),    # not by a clear margin everywhere
])
def test_projection_needs_a_clear_gain_in_every_fold(monkeypatch, small_dataset, fold_errors, project):
    import pgnn_ffw_ros.core.selection as selection
    import pgnn_ffw_ros.core.training as training

    errors = iter(e for pair in fold_errors for e in pair)
    monkeypatch.setattr(training, "train_once", lambda *a, **k: None)
    monkeypatch.setattr(selection, "validation_error", lambda model, held_out, *, project, since: next(errors))
    monkeypatch.setattr(selection, "model_only_error", lambda *a, since: 1.0)
    rec = selection.recommend_projection(small_dataset, TrainingOptions(validation_folds=2))
    assert rec["project"] is project
    np.testing.assert_allclose(rec["fold_ratios"], [p / u for u, p in fold_errors])


@pytest.mark.parametrize("fold_errors, project", [
    ([(1.0, 0.5)] * 4, True),
    ([(5.0, 4.0)] + [(0.1, 0.3)] * 3, False),  # the means (1.325 against 1.225) would project
])
def test_lam_auto_recommends_projection_by_the_same_rule_as_validation_folds(fold_errors, project):
    data = _dataset(StribeckPlant())

    def sweep(path_of_fold, folds):  # stands in for the K-fold trainings: every λ scores alike, so λ = 1e2
        return [(1.0, [(lam, *fold_errors[i]) for lam in LAMBDA_GRID]) for i, _ in enumerate(folds)]

    model = train(data, options=TrainingOptions(lam="auto", **QUICK), map=sweep)
    rec = model.metadata["projection"]
    assert model.lam == LAMBDA_GRID[0] and rec["project"] is project and rec["folds"] == 4
    np.testing.assert_allclose(rec["fold_ratios"], [p / u for u, p in fold_errors])


@pytest.mark.parametrize("record, projected, warns", [
    ({"error_unprojected": 0.2, "error_projected": 0.1, "error_model_only": 0.15}, True, False),
    ({"error_unprojected": 0.2, "error_projected": 0.1, "error_model_only": 0.15}, False, True),  # as inference runs
    ({"error_unprojected": 0.15, "error_projected": 0.3, "error_model_only": 0.15}, False, True),  # equal: no gain
    ({"error_unprojected": 0.2, "error_projected": 0.3}, False, False),  # no model-only figure: nothing to say
    # A linear plant: both exact to round-off (as measured on one, 7.2e-16 against 4.7e-16), so no warning ...
    ({"error_unprojected": 7.2e-16, "error_projected": 6.9e-16, "error_model_only": 4.7e-16}, False, False),
    ({"error_unprojected": 0.9e-6, "error_projected": 0.9e-6, "error_model_only": 1e-9}, False, False),
    # ... but a network that adds more than round-off to an exact model is warned of.
    ({"error_unprojected": 2e-6, "error_projected": 2e-6, "error_model_only": 1e-15}, False, True),
])
def test_the_network_is_warned_of_where_it_does_not_beat_the_model_alone_held_out(record, projected, warns):
    warning = network_gain_warning({**record, "folds": 2}, projected=projected)
    assert (warning is not None) is warns
    if warns:
        which = record["error_projected" if projected else "error_unprojected"]
        assert f"{which:.3g} with it" in warning and f"against {record['error_model_only']:.3g}" in warning


@pytest.mark.parametrize("with_network, model_only, due", [
    (0.2, 0.1, True), (0.3, 0.1, True), (0.199, 0.1, False),  # at least 2×, exactly as the rule says
    (0.15, 0.1, False), (0.1, 0.1, False),  # warned of only
    (2e-15, 1e-15, False),  # round-off either way: no warning, so nothing to drop
])
def test_the_network_is_dropped_only_where_it_at_least_doubles_the_model_alone_s_held_out_error(
        with_network, model_only, due):
    record = {"error_unprojected": with_network, "error_projected": 9.0, "error_model_only": model_only, "folds": 2}
    assert NETWORK_DROP_RATIO == 2.0 and network_drop_due(record, projected=False) is due
    assert network_drop_due({k: v for k, v in record.items() if k != "error_model_only"}, projected=False) is False
    if due:
        assert "it was dropped" in network_gain_warning(record, projected=False, dropped=True)


def test_a_network_that_at_least_doubles_the_held_out_error_is_dropped_for_the_model_alone(
        tmp_path, capsys, stiff_axis_recording):
    from pgnn_ffw_ros.core.data import read_dataset

    bag = stiff_axis_recording
    data = read_dataset(bag)
    dropped = train(data, options=TrainingOptions(seed=0))
    kept = train(data, options=TrainingOptions(seed=0, drop_unhelpful_network=False))
    alone = train(data, options=TrainingOptions(cost="model"))
    rec = kept.metadata["projection"]
    assert network_drop_due(rec, projected=kept.projects())  # about 3.2× (measured)
    assert dropped.cost == "model" and dropped.network is None and kept.cost == "p"
    np.testing.assert_array_equal(dropped.theta, alone.theta)  # the closed-form fit on the same data
    info = dropped.metadata["network_dropped"]
    assert info["cost"] == "p" and info["ratio_rule"] == NETWORK_DROP_RATIO
    assert info["evidence"]["error_model_only"] == pytest.approx(rec["error_model_only"], rel=1e-12)
    (warning,) = [w for w in dropped.metadata["warnings"] if w.startswith("the network does not lower")]
    assert "it was dropped and this filter is the physics model alone" in warning
    assert "drop_unhelpful_network false keeps it" in warning
    (kept_warning,) = [w for w in kept.metadata["warnings"] if w.startswith("the network does not lower")]
    assert "dropped" not in kept_warning and "can do worse than its model alone" in kept_warning
    r = data.trajectories[0].r
    np.testing.assert_array_equal(dropped(r).f, alone(r).f)
    save_model(dropped, tmp_path / "m.safetensors")
    assert load_model(tmp_path / "m.safetensors").metadata["network_dropped"]["cost"] == "p"
    capsys.readouterr()
    assert main(["train", "--dataset", str(bag), "--out", str(tmp_path / "cli.safetensors"), "--seed", "0"]) == 0
    out, err = capsys.readouterr()
    assert "trained model (the network of cost p was dropped)" in out and "it was dropped" in err


def test_a_j_p_inf_network_is_checked_held_out_and_dropped_like_the_others(stiff_axis_recording):
    from pgnn_ffw_ros.core.data import read_dataset

    data = read_dataset(stiff_axis_recording)
    kept = train(data, options=TrainingOptions(cost="pinf", seed=0, drop_unhelpful_network=False))
    rec = kept.metadata["projection"]
    assert network_drop_due(rec, projected=True)  # 0.022 against 0.0035 (measured)
    (warning,) = [w for w in kept.metadata["warnings"] if w.startswith("the network does not lower")]
    assert f"{rec['error_projected']:.3g} with it (projected)" in warning and "dropped" not in warning
    dropped = train(data, options=TrainingOptions(cost="pinf", seed=0))
    assert dropped.cost == "model" and dropped.network is None and kept.cost == "pinf"
    np.testing.assert_array_equal(dropped.theta, train(data, options=TrainingOptions(cost="model")).theta)
    assert dropped.metadata["network_dropped"]["cost"] == "pinf"
    assert dropped.metadata["network_dropped"]["evidence"] == rec
    assert what_was_trained(dropped) == "model (the network of cost pinf was dropped)"


def test_a_network_that_cannot_learn_the_nonlinearity_is_warned_of_and_one_that_can_is_not():
    # A cogging period of 2 cm over moves of 25-50 cm is too fine for a 5-5 tanh network: it fits the
    # training trajectories and does worse than the model alone on the held-out ones.
    cogging = train(_dataset(StribeckPlant(cogging_amplitude=3.0, cogging_period=0.02)),
                    options=TrainingOptions(**QUICK))
    rec = cogging.metadata["projection"]
    assert rec["error_unprojected"] > 1.05 * rec["error_model_only"]
    assert any(w.startswith("the network does not lower the error") for w in cogging.metadata["warnings"])
    friction = train(_dataset(StribeckPlant()), options=TrainingOptions(**QUICK))
    rec = friction.metadata["projection"]
    assert rec["error_unprojected"] < 0.5 * rec["error_model_only"]
    assert not any("network does not lower" in w for w in friction.metadata.get("warnings", []))


def test_folds_hold_out_whole_trajectories():
    folds = trajectory_folds(7, 3)
    assert [sorted(v) for _, v in folds] == [[0, 3, 6], [1, 4], [2, 5]]
    for tr, va in folds:
        assert not set(tr) & set(va) and sorted(tr + va) == list(range(7))


def test_folds_deal_each_direction_round_the_folds():
    """Moves there and back cut at their rests alternate: j mod 2 would put each direction in a fold of its own."""
    groups = ["+", "-"] * 4
    folds = trajectory_folds(8, 2, groups=groups)
    assert [sorted(v) for _, v in folds] == [[0, 1, 4, 5], [2, 3, 6, 7]]
    for tr, va in folds:
        assert {groups[j] for j in tr} == {groups[j] for j in va} == {"+", "-"}
        assert not set(tr) & set(va) and sorted(tr + va) == list(range(8))
    assert trajectory_folds(7, 3, groups=["+-"] * 7) == trajectory_folds(7, 3)  # one group: j mod k
    # A direction of fewer trajectories than folds is trained on in every fold, and held out in none.
    assert trajectory_folds(3, 2, groups=["+", "-", "+"]) == [([1, 2], [0]), ([0, 1], [2])]
    assert trajectory_folds(5, 2, groups=["+", "-", "+", "", "+"]) == [([1, 2, 3], [0, 4]), ([0, 1, 3, 4], [2])]
    assert trajectory_folds(2, 2, groups=["+", "-"]) == [([1], [0]), ([0], [1])]  # every group that small
    with pytest.raises(ValueError, match="groups names 3 trajectories, not 4"):
        trajectory_folds(4, 2, groups=["+"] * 3)


def _moves(fs=200.0):
    """A move forward, one back, one there and back, and a rest with a little noise."""
    from pgnn_ffw_ros.core.references import point_to_point

    plant = StribeckPlant()
    rest = 1e-4 * np.random.default_rng(0).standard_normal(200)
    refs = [point_to_point(0.3, 0.4, 2.0, 20.0, 300.0, fs, rest_before=0.1, rest_after=0.1),
            point_to_point(-0.3, 0.4, 2.0, 20.0, 300.0, fs, rest_before=0.1, rest_after=0.1),
            back_and_forth(0.3, 0.4, 2.0, 20.0, 300.0, fs, dwell=0.05), rest]
    return Dataset([Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs)) for j, r in enumerate(refs)],
                   fs, source="moves")


def test_each_trajectory_s_directions_are_judged_against_the_dataset_s_peak_speed():
    assert direction_groups(_moves()) == ["+", "-", "+-", ""]


def test_validation_trains_every_fold_on_both_directions_of_alternating_moves(monkeypatch):
    import pgnn_ffw_ros.core.selection as selection
    import pgnn_ffw_ros.core.training as training

    data = _moves()
    alternating = Dataset([dataclasses.replace(data.trajectories[j % 2], trajectory_id=str(j)) for j in range(6)],
                          data.sample_rate, source="alternating")
    trained_on = []
    monkeypatch.setattr(training, "train_once", lambda part, **k: trained_on.append(direction_groups(part)))
    monkeypatch.setattr(selection, "validation_error", lambda *a, **k: 1.0)
    monkeypatch.setattr(selection, "model_only_error", lambda *a, **k: 1.0)
    selection.recommend_projection(alternating, TrainingOptions(validation_folds=2))
    assert len(trained_on) == 2 and all(sorted(groups) == ["+", "+", "-"] or sorted(groups) == ["+", "-", "-"]
                                        for groups in trained_on), trained_on


def _one_trajectory(plant, **kw):
    """The moves of :func:`_dataset` one after another, as a recording without long rests: one trajectory."""
    data = _dataset(plant, **kw)
    r = np.concatenate([tr.r for tr in data.trajectories])  # each move ends at rest where it started
    fs = data.sample_rate
    return Dataset([Trajectory("0", np.arange(r.size) / fs, r, plant.inverse(r, fs))], fs, source="one")


def test_one_trajectory_is_validated_by_a_split_in_time_scored_with_the_filter_run_over_all_of_it():
    data = _one_trajectory(StribeckPlant())
    options = TrainingOptions(**QUICK)
    model = train(data, options=options)
    rec = model.metadata["projection"]
    assert rec["folds"] == 1 and rec["method"].startswith("one trajectory split in time: trained on its first 80%")
    part = train(data.first_part(TIME_SPLIT), options=options.replace(validation_folds=0))
    tr = data.trajectories[0]
    k = int(round(TIME_SPLIT * len(tr)))
    for project, key in ((False, "error_unprojected"), (True, "error_projected")):
        f = part(tr.r, project_network_output=project).f  # over the whole trajectory: no warm-up at k
        assert rec[key] == pytest.approx(np.linalg.norm(f[k:] - tr.f[k:]) / np.linalg.norm(tr.f[k:]), rel=1e-12)
    assert rec["error_unprojected"] < 0.5 * rec["error_model_only"]  # the network learns the friction
    assert not any("network does not lower" in w for w in model.metadata.get("warnings", []))


def test_one_j_p_inf_trajectory_is_checked_by_the_same_split_in_time():
    data = _one_trajectory(StribeckPlant())
    rec = train(data, options=TrainingOptions(cost="pinf", **QUICK)).metadata["projection"]
    assert rec["folds"] == 1 and rec["project"] is True and rec["method"].startswith("one trajectory split in time")
    part = train(data.first_part(TIME_SPLIT), options=TrainingOptions(cost="pinf", validation_folds=0, **QUICK))
    tr = data.trajectories[0]
    k = int(round(TIME_SPLIT * len(tr)))
    f = part(tr.r).f
    assert rec["error_projected"] == pytest.approx(np.linalg.norm(f[k:] - tr.f[k:]) / np.linalg.norm(tr.f[k:]),
                                                   rel=1e-12)
    assert rec["error_projected"] < 0.8 * rec["error_model_only"]  # 0.035 against 0.054 (measured)


def test_one_trajectory_whose_network_does_not_help_later_on_is_warned_of():
    cogging = train(_one_trajectory(StribeckPlant(cogging_amplitude=3.0, cogging_period=0.02)),
                    options=TrainingOptions(**QUICK))
    rec = cogging.metadata["projection"]
    assert rec["folds"] == 1 and rec["error_unprojected"] > rec["error_model_only"]
    (warning,) = [w for w in cogging.metadata["warnings"] if w.startswith("the network does not lower")]
    assert "on held-out data" in warning
    assert "(trained on the first 80% of one trajectory, the rest held out)" in warning


def test_one_trajectory_whose_first_part_cannot_be_trained_on_gets_no_recommendation():
    fs = 200.0
    move = back_and_forth(0.3, 0.4, 2.0, 20.0, 300.0, fs, dwell=0.05)
    r = np.concatenate([np.zeros(9 * move.size), move])  # at rest for 90%: the first 80% excites nothing
    plant = StribeckPlant()
    data = Dataset([Trajectory("0", np.arange(r.size) / fs, r, plant.inverse(r, fs))], fs, source="late")
    rec = train(data, options=TrainingOptions(**QUICK)).metadata["projection"]
    assert rec["project"] is False and "cannot be trained on alone" in rec["note"]
    assert rec["note"].endswith("no recommendation, auto does not project")
    pinf = train(data, options=TrainingOptions(cost="pinf", **QUICK))  # the record does not contradict the filter
    rec = pinf.metadata["projection"]
    assert rec["project"] is True and pinf.projects() and "cannot be trained on alone" in rec["note"]
    assert rec["note"].endswith("no check of the network; J_P,∞ projects by construction")
    assert not any("network does not lower" in w for w in pinf.metadata.get("warnings", []))


def test_lam_auto_on_one_trajectory_takes_the_lowest_error_of_a_split_in_time(tmp_path, capsys):
    data = _one_trajectory(StribeckPlant())
    model = train(data, options=TrainingOptions(lam="auto", **QUICK))
    sweep = model.metadata["selection"]["lam"]
    assert sweep["folds"] == 1 and sweep["standard_error"] == [0.0] * len(LAMBDA_GRID)
    assert model.lam == sweep["chosen"] == LAMBDA_GRID[int(np.argmin(sweep["mean_error"]))]
    assert "one split in time" in sweep["rule"]
    # The split's errors, as a training on the first 80% scores the rest, by hand: the sweep's first λ
    # (trained cold) and the model alone.
    tr, k = data.trajectories[0], int(round(TIME_SPLIT * len(data.trajectories[0])))
    part = data.first_part(TIME_SPLIT)

    def held_out_error(m):
        f = m(tr.r, project_network_output=False).f
        return np.linalg.norm(f[k:] - tr.f[k:]) / np.linalg.norm(tr.f[k:])

    first = train(part, options=TrainingOptions(lam=LAMBDA_GRID[0], validation_folds=0, **QUICK))
    assert sweep["fold_errors"][0][0] == pytest.approx(held_out_error(first), rel=1e-12)
    alone = train(part, options=TrainingOptions(cost="model", validation_folds=0))
    assert sweep["fold_errors_model_only"][0] == pytest.approx(held_out_error(alone), rel=1e-12)
    assert model.metadata["projection"]["method"].startswith("the lam auto split in time at the chosen λ")
    write_dataset(data, tmp_path / "one.csv")
    assert main(["train", "--dataset", str(tmp_path / "one.csv"), "--out", str(tmp_path / "m.safetensors"),
                 "--lam", "auto", "--lbfgs-iterations", "20"]) == 0
    assert "(one trajectory split in time at 80%, the lowest held-out error)" in capsys.readouterr().err


def test_lam_auto_refuses_one_trajectory_whose_first_part_cannot_be_trained_on(tmp_path, capsys):
    fs = 200.0
    move = back_and_forth(0.3, 0.4, 2.0, 20.0, 300.0, fs, dwell=0.05)
    r = np.concatenate([np.zeros(9 * move.size), move])  # at rest for 90%: the first 80% excites nothing
    data = Dataset([Trajectory("0", np.arange(r.size) / fs, r, StribeckPlant().inverse(r, fs))], fs, source="late")
    with pytest.raises(TrainingConfigError, match="lam auto on one trajectory trains on its first 80%") as info:
        train(data, options=TrainingOptions(lam="auto", **QUICK))
    assert "cannot be trained on alone" in str(info.value) and info.value.option == "lam"
    write_dataset(data, tmp_path / "late.csv")
    assert main(["train", "--dataset", str(tmp_path / "late.csv"), "--out", str(tmp_path / "m"), "--lam", "auto"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "give lam a value" in err


def test_the_first_part_of_a_dataset_is_each_trajectory_cut_in_time():
    data = _dataset(StribeckPlant())
    part = data.first_part(0.8)
    assert part.source == "small [first 80%]" and len(part) == len(data)
    for a, b in zip(part.trajectories, data.trajectories):
        k = int(round(0.8 * len(b)))
        assert len(a) == k and a.trajectory_id == b.trajectory_id
        np.testing.assert_array_equal(a.r, b.r[:k])
        np.testing.assert_array_equal(a.f, b.f[:k])
        np.testing.assert_array_equal(a.t, b.t[:k])
