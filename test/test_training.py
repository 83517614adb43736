# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Training: where θ starts, the closed-form step of every cost, variable projection, failures, and the units of f."""

import numpy as np
import pytest
import torch

from pgnn_ffw_ros.core.costs import COSTS, cost_spec, outside_region_penalty
from pgnn_ffw_ros.core.data import Dataset, Trajectory
from pgnn_ffw_ros.core.errors import DatasetError, TrainingConfigError, TrainingError
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.region import RegionSpec, sample_outside
from pgnn_ffw_ros.core.references import back_and_forth
from pgnn_ffw_ros.core.training_options import START_SCREEN_ITERATIONS
from pgnn_ffw_ros.core.training import (RESIDUAL_RMS, TrainingOptions, _NormalEquations, least_squares_theta,
                                        solve_theta_and_output_layer, stack_dataset, target_scale, train, train_once)

INPUTS = ("r", "dr", "d2r")

# No iteration at all: θ comes back where it started.
# An untrained network: the held-out check would drop it (drop_unhelpful_network), and these tests are of the start.
NO_STEPS = dict(lbfgs_iterations=0, polish_iterations=0, max_iterations=0, output_layer_solve=False,
                drop_unhelpful_network=False)
# Every cost with a network, with each option it allows.
NETWORK_CASES = [(name, extra) for name, spec in COSTS.items() if spec.uses_network
                 for extra in ([{}] + ([{"region": "dr=-0.6:0.6"}] if "region" in spec.allows else [])
                               + ([{"fixed_theta": (0.0, 1.0, 5.0)}] if "fixed_theta" in spec.allows else []))]


def _ids(case):
    return case[0] + "".join(f"-{k}" for k in case[1])


@pytest.mark.parametrize("cost", ["ls", "p"])
def test_theta_starts_at_the_model_only_least_squares(small_dataset, cost):
    model = train(small_dataset, options=TrainingOptions(cost=cost, **NO_STEPS))
    np.testing.assert_allclose(model.theta, least_squares_theta(stack_dataset(small_dataset, "r,dr,d2r")),
                               rtol=1e-10, atol=1e-12)


def test_theta_can_start_at_zero(small_dataset):
    model = train(small_dataset, options=TrainingOptions(cost="p", theta_init="zero", **NO_STEPS))
    np.testing.assert_array_equal(model.theta, np.zeros(3))
    assert model.metadata["options"]["theta_init"] == "zero"


def test_unknown_theta_init_is_refused():
    with pytest.raises(TrainingConfigError, match="theta_init"):
        TrainingOptions(theta_init="random")


def test_training_does_not_touch_the_callers_random_state(small_dataset):
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    a = train(small_dataset, options=TrainingOptions(seed=4, lbfgs_iterations=3))
    assert torch.equal(torch.random.get_rng_state(), before)
    b = train(small_dataset, options=TrainingOptions(seed=4, lbfgs_iterations=3))
    np.testing.assert_array_equal(a.theta, b.theta)  # the seed alone decides


def _loss_and_grads(model, data, opts, cost):
    net = model.network.requires_grad_(True)
    theta = torch.tensor(model.theta, requires_grad=True)
    loss = cost_spec(cost).loss(theta, net(data.inputs), data, opts.lam)
    if opts.region:
        virtual = torch.from_numpy(sample_outside(RegionSpec.parse(opts.region, INPUTS), data.inputs.numpy(), INPUTS,
                                                  n_samples=opts.outside_samples, seed=opts.seed))
        loss = loss + outside_region_penalty(net(virtual), opts.outside_weight)
    return torch.autograd.grad(loss, [theta, net.output_layer.weight], allow_unused=True)


@pytest.mark.parametrize("case", NETWORK_CASES, ids=_ids)
def test_closed_form_step_is_the_exact_optimum_of_every_cost(small_dataset, case):
    """The rows the closed-form step derives from a cost's spec agree with the cost's own loss.

    After the step the gradient in W_L vanishes, and in θ where the cost trains
    it; before the step it did not (the step is not trivially at rest).
    """
    cost, extra = case
    opts = TrainingOptions(cost=cost, lam=0.01 if cost == "p" else 0.0, seed=3, lbfgs_iterations=5,
                           variable_projection=False, **extra)
    data = stack_dataset(small_dataset, "r,dr,d2r")
    scale = float(data.target.pow(2).mean())
    solved = train(small_dataset, options=opts)
    g_theta, g_w = _loss_and_grads(solved, data, opts, cost)
    assert float(g_w.abs().max()) < 1e-10 * scale
    if cost_spec(cost).trains_theta and "fixed_theta" not in extra:
        assert float(g_theta.abs().max()) < 1e-10 * scale
    _, g_w_before = _loss_and_grads(train(small_dataset, options=opts.replace(output_layer_solve=False)), data,
                                    opts, cost)
    assert float(g_w_before.abs().max()) > 1e-6 * scale


@pytest.mark.parametrize("case", NETWORK_CASES, ids=_ids)
def test_normal_equations_agree_with_the_exact_solve(small_dataset, case):
    """Variable projection's fast solve gives what the exact least squares gives, for every cost and option."""
    cost, extra = case
    opts = TrainingOptions(cost=cost, lam=0.3 if cost == "p" else 0.0, seed=1, outside_weight=2.0, **extra, **NO_STEPS)
    model = train(small_dataset, options=opts)
    data = stack_dataset(small_dataset, "r,dr,d2r")
    virtual = None
    if opts.region:
        virtual = torch.from_numpy(sample_outside(RegionSpec.parse(opts.region, INPUTS), data.inputs.numpy(), INPUTS,
                                                  n_samples=opts.outside_samples, seed=opts.seed))
    theta0 = (torch.tensor(opts.fixed_theta, dtype=torch.float64) if opts.fixed_theta
              else torch.from_numpy(least_squares_theta(data)))
    exact_theta, exact_w = solve_theta_and_output_layer(model.network, theta0.numpy(), data, opts, virtual)
    with torch.no_grad():
        h = model.network.last_hidden(data.inputs)
        hv = model.network.last_hidden(virtual) if virtual is not None else None
        theta, w = _NormalEquations(cost_spec(cost), opts, data).solve(h, hv, theta0)
    np.testing.assert_allclose(w.numpy(), exact_w, rtol=1e-6, atol=1e-8 * np.abs(exact_w).max())
    np.testing.assert_allclose(theta.numpy(), exact_theta, rtol=1e-8, atol=1e-10)


def test_variable_projection_reaches_a_lower_cost_than_plain_lbfgs_in_the_same_iterations(small_dataset):
    plain = train(small_dataset, options=TrainingOptions(lbfgs_iterations=40, variable_projection=False, seed=2))
    projected = train(small_dataset, options=TrainingOptions(lbfgs_iterations=40, seed=2))
    assert projected.metadata["training"]["final_loss"] < plain.metadata["training"]["final_loss"]


def test_corollary_1_exactly_on_a_linear_plant(small_dataset):
    """Linear plant: J_P gives θ = a and C_φ = 0 on the data, to round-off, after a short training."""
    plant = StribeckPlant(stribeck_damping=1.0)
    fs = small_dataset.sample_rate
    linear = Dataset([Trajectory(t.trajectory_id, t.t, t.r, plant.inverse(t.r, fs))
                      for t in small_dataset.trajectories], fs)
    model = train(linear, options=TrainingOptions(cost="p", lbfgs_iterations=30))
    a = plant.linear_coefficients
    assert np.linalg.norm(model.theta - a) / np.linalg.norm(a) < 1e-9
    out = model(small_dataset.trajectories[0].r)
    assert np.linalg.norm(out.f_C) / np.linalg.norm(out.f) < 1e-9


def _swinging_joint(inertia=0.05, damping=0.2, mgl=3.0, phi=0.3, friction=None, fs=500.0, centred=False):
    """Three back-and-forth swings of a rotary joint under gravity: f = J r̈ + b ṙ + m g l sin(r + φ) (+ friction).

    From r = 0, or ``centred`` about it (from −distance/2).
    """
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    trajectories = []
    for j, distance in enumerate((1.0, 2.0, 3.0)):  # radians: sin and cos apart over the swings
        r = back_and_forth(distance, 2.0, 10.0, 200.0, 1e4, fs) - (distance / 2 if centred else 0.0)
        d = discrete_derivatives(r, fs, 2)
        f = inertia * d[2] + damping * d[1] + mgl * np.sin(d[0] + phi)
        if friction is not None:
            f = f + friction.nonlinearity(d[1], d[0])
        trajectories.append(Trajectory(f"swing{j}", np.arange(r.size) / fs, r, f))
    return Dataset(trajectories, fs)


def test_gravity_on_a_rotary_joint_is_in_the_basis_as_sin_and_cos(tmp_path):
    """f = J r̈ + b ṙ + m g l sin(r + φ) lies in the basis d2r, dr, sin(r), cos(r): θ = [J, b, mgl cos φ, mgl sin φ].

    Corollary 1 with a basis nonlinear in r: J_P gives the true θ and C_φ = 0 on the data to round-off,
    and the filter keeps them through its model file.
    """
    from pgnn_ffw_ros.core.model_file import load_model, save_model

    inertia, damping, mgl, phi = 0.05, 0.2, 3.0, 0.3
    joint = _swinging_joint(inertia, damping, mgl, phi)
    model = train(joint, options=TrainingOptions(cost="p", basis=("d2r", "dr", "sin(r)", "cos(r)"),
                                                 lbfgs_iterations=30))
    assert "warnings" not in model.metadata
    truth = np.array([inertia, damping, mgl * np.cos(phi), mgl * np.sin(phi)])
    assert np.linalg.norm(model.theta - truth) / np.linalg.norm(truth) < 1e-9
    swing = joint.trajectories[1]
    out = model(swing.r)
    assert np.linalg.norm(out.f_C) / np.linalg.norm(out.f) < 1e-9
    np.testing.assert_allclose(out.f, swing.f, rtol=0, atol=1e-9 * np.abs(swing.f).max())
    loaded = load_model(save_model(model, tmp_path / "joint.safetensors"))
    assert loaded.basis.names == ("d2r", "dr", "sin(r)", "cos(r)")
    np.testing.assert_array_equal(loaded(swing.r).f, out.f)


def test_a_rotary_joints_gravity_the_basis_lacks_is_warned_of_with_sin_and_cos():
    """The constant-load warning fires on gravity that varies with the angle, and names sin(r), cos(r)."""
    joint = _swinging_joint(friction=StribeckPlant(mass=0.05, viscous_damping=0.2, stribeck_damping=2.0))
    (warning,) = train(joint, options=TrainingOptions(cost="model")).metadata["warnings"]
    assert "constant part" in warning and "basis 1,r,dr,d2r" in warning
    assert "If r is the angle of a rotary joint" in warning and "(basis r,dr,d2r,sin(r),cos(r))" in warning
    fixed = train(joint, options=TrainingOptions(cost="model", basis="r,dr,d2r,sin(r),cos(r)"))
    assert "warnings" not in fixed.metadata


@pytest.mark.parametrize("basis", ["r,dr,d2r", "1,r,dr,d2r"])
def test_gravity_without_a_constant_part_is_warned_of_with_sin_and_cos(basis):
    """A joint swinging about the angle it hangs at (φ = 0): its gravity has no constant part, and r takes up
    most of it; the hint does not wait for the constant-load warning, nor need the basis to lack '1'."""
    friction = StribeckPlant(mass=0.05, viscous_damping=0.2, stribeck_damping=2.0)
    joint = _swinging_joint(phi=0.0, friction=friction, centred=True)
    model = train(joint, options=TrainingOptions(cost="model", basis=basis))
    (warning,) = model.metadata["warnings"]
    assert warning.startswith(f"f has a part that varies with r which the basis {basis} cannot express")
    assert f"(basis {basis},sin(r),cos(r))" in warning and "constant part" not in warning
    fixed = train(joint, options=TrainingOptions(cost="model", basis=f"{basis},sin(r),cos(r)"))
    assert "warnings" not in fixed.metadata
    assert fixed.theta_by_name["d2r"] == pytest.approx(0.05, rel=0.02)  # J
    assert abs(model.theta_by_name["d2r"] / 0.05 - 1) > 0.1  # without them J takes a share of the gravity


def test_the_rotary_gravity_loss_is_zero_where_f_is_in_the_basis_with_sin_and_cos():
    """L_g against its closed form: f = J r̈ + b ṙ + G sin(r + φ) leaves round-off; a constant leaves the rest."""
    from pgnn_ffw_ros.core.signals import Basis
    from pgnn_ffw_ros.core.training import constant_load, rotary_gravity_loss

    joint, basis = _swinging_joint(), Basis.parse("r,dr,d2r")
    stacked = stack_dataset(joint, basis, ())
    reference = np.concatenate([tr.r for tr in joint.trajectories])
    rms = float(np.sqrt(np.mean(stacked.target.numpy() ** 2)))
    assert rotary_gravity_loss(stacked, reference) < (1e-10 * rms) ** 2
    assert constant_load(stacked, basis)["loss_with_constant"] > (1e-3 * rms) ** 2


def test_the_papers_procedure_is_still_available(small_dataset):
    """L-BFGS 50, Adam to the tolerance rule, no variable projection: the options of Section V."""
    opts = TrainingOptions(lbfgs_iterations=50, variable_projection=False, max_iterations=120, polish_iterations=10,
                           validation_folds=0)  # the paper validates nothing (the study's methods neither)
    st = train(small_dataset, options=opts).metadata["training"]
    assert st["lbfgs_iterations"] == 50 and st["adam_iterations"] == 120 and st["polish_iterations"] == 10


def test_a_non_finite_loss_fails_the_training(small_dataset):
    with pytest.raises(TrainingError, match="not finite"):
        train(small_dataset, options=TrainingOptions(lam=1e308, lbfgs_iterations=3))
    with np.errstate(over="ignore"):  # the infinite forces are the point
        huge = Dataset([Trajectory(t.trajectory_id, t.t, t.r, t.f * 1e308) for t in small_dataset.trajectories],
                       small_dataset.sample_rate, source="mem")
    with pytest.raises(DatasetError, match=r"trajectory '0': f: sample \d+ is (inf|-inf|.*overflow)"):
        train(huge, options=TrainingOptions(lbfgs_iterations=3))


def test_constant_load_against_its_closed_form():
    """f = Mθ + c + white noise: with the constant, the loss is the noise's variance, and the constant is c."""
    from pgnn_ffw_ros.core.signals import Basis, discrete_derivatives
    from pgnn_ffw_ros.core.training import constant_load

    fs, rng, sigma, c = 500.0, np.random.default_rng(2), 0.01, 3.0
    trajs = []
    for j in range(3):
        t = np.arange(2000) / fs
        r = (0.2 + 0.1 * j) * (1 - np.cos(2 * np.pi * t / t[-1]))
        d = discrete_derivatives(r, fs, 2)
        f = 2.0 * d[0] + 1.0 * d[1] + 5.0 * d[2] + c + sigma * rng.standard_normal(r.size)
        trajs.append(Trajectory(str(j), t, r, f))
    basis = Basis.parse("r,dr,d2r")
    load = constant_load(stack_dataset(Dataset(trajs, fs), basis, ()), basis)
    n = 3 * 2000
    assert load["constant"] == pytest.approx(c, abs=5 * sigma)
    assert load["loss_with_constant"] == pytest.approx(sigma ** 2 * (n - 4) / n, rel=0.1)
    assert load["loss"] > 100 * load["loss_with_constant"]
    assert constant_load(stack_dataset(Dataset(trajs, fs), Basis.parse("1,r,dr,d2r"), ()),
                         Basis.parse("1,r,dr,d2r")) is None


def test_a_constant_load_the_basis_lacks_is_warned_of_and_the_warning_names_the_basis_that_has_it(small_dataset):
    """A vertical axis: gravity is a constant force, which r, dr, d2r cannot express."""
    loaded = Dataset([Trajectory(t.trajectory_id, t.t, t.r, t.f + 2.0) for t in small_dataset.trajectories],
                     small_dataset.sample_rate, source="mem")
    plain = train(loaded, options=TrainingOptions(cost="model"))
    (warning,) = plain.metadata["warnings"]
    assert "constant part" in warning and "about 2.0" in warning and "basis 1,r,dr,d2r" in warning
    assert "rotary" not in warning  # a constant is all there is: sin(r) and cos(r) do no better
    fixed = train(loaded, options=TrainingOptions(cost="model", basis="1,r,dr,d2r"))
    assert "warnings" not in fixed.metadata
    assert fixed.theta_by_name["1"] == pytest.approx(2.0, abs=0.05)
    assert "warnings" not in train(small_dataset, options=TrainingOptions(cost="model")).metadata


@pytest.mark.parametrize("share, warned", [(1e-12, False), (1e-4, True)])
def test_a_constant_at_round_off_is_no_load_but_a_small_real_one_is(small_dataset, share, warned):
    """f = Mθ + c on a linear plant: the model-only residual is c alone, and the constant would take all of it.

    At 1e-12 of f's RMS that residual is round-off (a linear plant's exact data, f = 5r, warned before of
    "a constant part of about 1.2e-14"); at 1e-4 it is a load, and reported.
    """
    from pgnn_ffw_ros.core.signals import Basis, discrete_derivatives
    from pgnn_ffw_ros.core.training import constant_load, roundoff_rms

    fs = small_dataset.sample_rate
    exact = [5.0 * d[0] + 2.0 * d[1] + 3.0 * d[2]
             for d in (discrete_derivatives(tr.r, fs, 2) for tr in small_dataset.trajectories)]
    c = share * float(np.sqrt(np.mean(np.concatenate(exact) ** 2)))
    data = Dataset([Trajectory(tr.trajectory_id, tr.t, tr.r, f + c)
                    for tr, f in zip(small_dataset.trajectories, exact)], fs, source="mem")
    basis = Basis.parse("r,dr,d2r")
    stacked = stack_dataset(data, basis, ())
    load = constant_load(stacked, basis)
    assert load["loss_with_constant"] < 1e-3 * load["loss"]  # the relative rule alone would warn at both
    assert (np.sqrt(load["loss"]) > roundoff_rms(stacked.target.numpy())) == warned
    warnings = train(data, options=TrainingOptions(cost="model")).metadata.get("warnings", [])
    assert [w for w in warnings if "constant part" in w] == (warnings if warned else []) and len(warnings) == warned


def test_a_training_trajectory_that_starts_moving_is_warned_of(small_dataset):
    """Cut in the middle of a move, its first acceleration is a velocity times f_s: an outlier that moves θ."""
    tr = small_dataset.trajectories[0]
    k = int(np.argmax(np.abs(np.diff(tr.r))))
    cut = Dataset([Trajectory("cut", tr.t[k:] - tr.t[k], tr.r[k:], tr.f[k:]), *small_dataset.trajectories[1:]],
                  small_dataset.sample_rate, source="mem")
    (warning,) = train(cut, options=TrainingOptions(cost="model")).metadata["warnings"]
    assert warning.startswith("1 of 3 training trajectories do not start at rest") and "trajectory 'cut'" in warning


def test_an_input_that_never_changes_is_refused_before_training(small_dataset):
    """A JointState recording of hardware without an effort interface: effort 0.0 throughout."""
    flat = Dataset([Trajectory(t.trajectory_id, t.t, t.r, np.zeros_like(t.f)) for t in small_dataset.trajectories],
                   small_dataset.sample_rate, source="flat.bag")
    with pytest.raises(DatasetError, match=r"flat.bag: f is 0.0 at every sample of every trajectory.*no effort"):
        train(flat, options=TrainingOptions(cost="model"))


# ------------------------------------------------------------------ units of f

def _in_units(dataset: Dataset, c: float) -> Dataset:
    """The same data with ``f`` in units ``1/c`` times as large (``f · c``)."""
    return Dataset([Trajectory(t.trajectory_id, t.t, t.r, t.f * c) for t in dataset.trajectories],
                   dataset.sample_rate, source=f"{dataset.source} × {c:g}")


def _same_filter_in_units(a, b, c: float) -> None:
    """``b`` is ``a`` with f, θ and the output layer ``c`` times as large, to the bit."""
    np.testing.assert_array_equal(b.theta, a.theta * c)
    out = "layers.%d.weight" % (len(a.network.layers) - 1)
    for (name, va), vb in zip(a.network.state_dict().items(), b.network.state_dict().values()):
        assert torch.equal(vb, va * c if name == out else va), name
    assert b.metadata["training"]["final_loss"] == a.metadata["training"]["final_loss"] * c * c
    assert b.metadata["training"]["target_scale"] == a.metadata["training"]["target_scale"] * c


@pytest.mark.parametrize("case", NETWORK_CASES + [("ls", {"variable_projection": False, "theta_init": "zero",
                                                          "max_iterations": 30})], ids=_ids)
def test_training_in_other_units_of_f_gives_the_same_filter_to_the_bit(small_dataset, case):
    """f in units 2²⁰ times smaller (a 5 g stage's forces are 1e-5 N): every phase takes the same steps."""
    cost, extra = case
    c = 2.0 ** -20
    options = TrainingOptions(cost=cost, lbfgs_iterations=15, **extra)
    scaled = options if options.fixed_theta is None else options.replace(
        fixed_theta=tuple(v * c for v in options.fixed_theta))
    a = train_once(small_dataset, options=options)
    b = train_once(_in_units(small_dataset, c), options=scaled)
    _same_filter_in_units(a, b, c)
    # A warm start is a filter in the data's own units.
    _same_filter_in_units(train_once(small_dataset, options=options, warm_start=a),
                          train_once(_in_units(small_dataset, c), options=scaled, warm_start=b), c)


def test_forces_a_hundred_thousand_times_smaller_are_fitted_as_well():
    """Unscaled, L-BFGS stopped after 6 of 60 iterations on f · 1e-5 and the network fitted nothing (loss 0.97 of
    the model-only loss, against 8.5e-4 in newtons)."""
    fs, plant = 200.0, StribeckPlant()
    trajs = []
    for j, (p, v) in enumerate([(0.3, 0.4), (0.5, 0.8), (0.4, 0.6)]):
        r = back_and_forth(p, v, 2.0, 20.0, 300.0, fs, dwell=0.05)
        trajs.append(Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs) * 1e-5))
    data = Dataset(trajs, fs, source="f in units of 1e5 N")
    model_only = train_once(data, options=TrainingOptions(cost="model")).metadata["training"]["final_loss"]
    stats = train_once(data, options=TrainingOptions(cost="p", lbfgs_iterations=60)).metadata["training"]
    assert stats["lbfgs_iterations"] == 60 and stats["final_loss"] < 1e-2 * model_only


def test_the_target_scale_is_the_power_of_two_that_brings_the_residual_nearest_its_rms():
    f = np.linspace(-3.0, 3.0, 101)
    for k in (-10, -1, 0, 1, 30):
        e = RESIDUAL_RMS * 2.0 ** k * np.where(np.arange(101) % 2, 1.0, -1.0)  # RMS exactly R · 2^k
        assert target_scale(f, e) == 2.0 ** k
        assert target_scale(f, e * 1.4) == 2.0 ** k and target_scale(f, e * 1.42) == 2.0 ** (k + 1)  # √2 ≈ 1.414
    rms_f = np.sqrt(np.mean(f ** 2))  # a linear plant: the residual is round-off, scaled no further than its floor
    assert target_scale(f, np.zeros_like(f)) == 2.0 ** round(np.log2(1e-6 * rms_f / RESIDUAL_RMS))


@pytest.mark.parametrize("variable_projection", [True, False])
def test_an_lbfgs_run_in_legs_is_the_run_in_one_to_the_bit(small_dataset, variable_projection):
    """What lets the best of several starts go on as if it had never stopped, and the convergence rule check
    the loss every few iterations: the same iterates, and the evaluation budget shared (here also cut to 30
    evaluations, so that it ends the run before its 80 iterations)."""
    from pgnn_ffw_ros.core import training

    options = TrainingOptions(variable_projection=variable_projection, lbfgs_iterations=80)
    data = stack_dataset(small_dataset, options.basis_spec, options.input_names)
    theta_ls = least_squares_theta(data)
    for budget in (None, 30):
        runs = []
        for legs in ((80,), (12, 80), (12, 7, 9, 80)):
            problem = training._initial_parameters(cost_spec("p"), options, data, theta_ls)
            training._prepare_projection(problem)
            run = training._LBFGSRun(problem, 80)
            run.budget = budget or run.budget
            for leg in legs:
                run.advance(leg)
            runs.append((run.done, run.evaluations, problem.snapshot(), problem.value(), run.loss, run.repeated))
        (done_one, evals_one, state_one, loss_one, last_one, _) = runs[0]
        assert budget is None or done_one < 80
        assert last_one == loss_one  # where the run ended, as the objective gives it
        for legs, (done, evals, state, loss, _, repeated) in zip(((12, 80), (12, 7, 9, 80)), runs[1:]):
            assert done == done_one and loss == loss_one
            # Each later leg's own first evaluation, not charged; a leg after the budget is spent does not run.
            assert evals == evals_one + repeated and (repeated == len(legs) - 1 if budget is None else repeated >= 1)
            assert all(torch.equal(a, b) for a, b in zip(state_one, state))


def test_lbfgs_stops_after_the_first_window_that_lowers_the_loss_by_less_than_the_tolerance(small_dataset):
    """The rule of ``_converge``, against legs of ``lbfgs_window`` run by hand; tolerance 0 is one run."""
    from pgnn_ffw_ros.core import training

    def run_of(**extra):
        options = TrainingOptions(lbfgs_iterations=300, **extra)
        data = stack_dataset(small_dataset, options.basis_spec, options.input_names)
        problem = training._initial_parameters(cost_spec("p"), options, data, least_squares_theta(data))
        training._prepare_projection(problem)
        return training._LBFGSRun(problem, 300)

    run = run_of(lbfgs_tolerance=0.02, lbfgs_window=10)
    done, converged = training._converge(run, 300)
    by_hand = run_of(lbfgs_tolerance=0.02, lbfgs_window=10)
    before, stop = by_hand.problem.value(), None
    while stop is None:
        by_hand.advance(10)
        if before - by_hand.loss <= 0.02 * abs(before):
            stop = by_hand.done
        before = by_hand.loss
    assert converged and done == stop and done % 10 == 0 and 10 < done < 300
    assert all(torch.equal(a, b) for a, b in zip(run.problem.snapshot(), by_hand.problem.snapshot()))
    one = run_of(lbfgs_tolerance=0.0)
    assert training._converge(one, 300) == (one.done, False) and one.evaluations <= one.budget
    for bad in (-1e-3, float("nan")):
        with pytest.raises(TrainingConfigError, match="lbfgs_tolerance"):
            TrainingOptions(lbfgs_tolerance=bad)


def test_a_converged_training_says_so_and_ends_where_its_loss_stopped_falling(small_dataset):
    st = train(small_dataset, options=TrainingOptions(lbfgs_iterations=300, lbfgs_tolerance=0.02, lbfgs_window=10,
                                                      validation_folds=0)).metadata["training"]
    assert st["stop_reason"] == "lbfgs_converged" and st["lbfgs_converged"] and st["lbfgs_iterations"] % 10 == 0
    st = train(small_dataset, options=TrainingOptions(lbfgs_iterations=15, lbfgs_tolerance=0.0, validation_folds=0)
               ).metadata["training"]
    assert not st["lbfgs_converged"] and st["stop_reason"] in ("lbfgs_iterations", "lbfgs_ended_early")
    st = train(small_dataset, options=TrainingOptions(lbfgs_iterations=0, max_iterations=3, validation_folds=0)
               ).metadata["training"]
    assert st["lbfgs_converged"] is False and st["stop_reason"] == "max_iterations"


def test_starts_auto_tries_two_networks_with_a_region_and_one_without():
    assert TrainingOptions().resolved_starts == 1
    assert TrainingOptions(region="dr=-0.6:0.6").resolved_starts == 2
    assert TrainingOptions(starts=3).resolved_starts == 3 and TrainingOptions(starts="3").resolved_starts == 3
    for bad in (0, 17, "two", 1.5):
        with pytest.raises(TrainingConfigError, match="starts"):
            TrainingOptions(starts=bad)


def test_the_start_of_lowest_loss_goes_on_and_the_first_start_is_the_one_start_training(small_dataset):
    quick = dict(lbfgs_iterations=80, validation_folds=0, seed=4)  # here: start 0 of 2, start 2 of 3
    one = train(small_dataset, options=TrainingOptions(starts=1, **quick))
    for starts in (2, 3):
        model = train(small_dataset, options=TrainingOptions(starts=starts, **quick))
        st = model.metadata["training"]
        losses = st["start_losses"]
        assert st["starts"] == starts and len(losses) == starts and st["start_chosen"] == int(np.argmin(losses))
        assert START_SCREEN_ITERATIONS < st["lbfgs_iterations"] <= 80 and "starts" not in one.metadata["training"]
        if st["start_chosen"] == 0:  # the first start is the seed's own network, run on as one run
            np.testing.assert_array_equal(model.theta, one.theta)
        else:  # another start: another network
            assert not np.array_equal(model.theta, one.theta)
    # Three starts include the two of two: the chosen screened loss cannot rise.
    assert min(train(small_dataset, options=TrainingOptions(starts=3, **quick)).metadata["training"]["start_losses"]) \
        <= min(train(small_dataset, options=TrainingOptions(starts=2, **quick)).metadata["training"]["start_losses"])


def test_the_stop_reason_of_an_lbfgs_only_training_is_lbfgs_s(small_dataset):
    """All iterations done, or fewer: torch's L-BFGS also ends on its evaluation budget (5/4 per iteration)."""
    done = {}
    for iterations in (1, 2, 15):
        st = train(small_dataset, options=TrainingOptions(lbfgs_iterations=iterations, validation_folds=0)
                   ).metadata["training"]
        done[iterations] = st["lbfgs_iterations"]
        assert st["stop_reason"] == ("lbfgs_iterations" if done[iterations] == iterations else "lbfgs_ended_early")
    # Two iterations have a budget of 2 evaluations: the start's and the first line search's.
    assert done[1] == 1 and done[2] == 1
    assert st["tanh_kernel"] == "logistic"  # recorded: its last bits differ from torch's and numpy's tanh
    st = train(small_dataset, options=TrainingOptions(lbfgs_iterations=5, max_iterations=3, validation_folds=0)
               ).metadata["training"]
    assert st["stop_reason"] == "max_iterations" and st["adam_iterations"] == 3


def test_the_singular_normal_equations_do_not_depend_on_where_their_inputs_lie(small_dataset, monkeypatch):
    """Two equal hidden units make the system singular (its Cholesky fails): the answer must not move with
    the addresses of the inputs, or a training would depend on the heap it ran on (torch's gelsy did)."""
    fallbacks = []
    lstsq = torch.linalg.lstsq
    monkeypatch.setattr(torch.linalg, "lstsq", lambda *a, **k: fallbacks.append(k.get("driver")) or lstsq(*a, **k))
    options = TrainingOptions()
    data = stack_dataset(small_dataset, options.basis_spec, options.input_names)
    equations = _NormalEquations(cost_spec("p"), options, data)
    rng = np.random.default_rng(0)
    h = torch.from_numpy(np.tanh(rng.normal(size=(5, data.n_samples))))
    h[4] = h[3]
    theta = torch.zeros(3, dtype=torch.float64)
    expected = equations.solve(h, None, theta)
    for offset in (2, 4, 6):  # 16, 32 and 48 bytes: allocators give 16-byte alignment at least
        moved = torch.empty(h.numel() + 8, dtype=h.dtype)[offset:offset + h.numel()].view(h.shape)
        moved.copy_(h)
        got = equations.solve(moved, None, theta)
        assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])
    assert fallbacks == ["gelsd"] * 4  # every solve took the singular path, so the test is about it


def test_a_training_is_the_same_on_another_heap(small_dataset):
    """Reproducible from its seed within one process, whatever was allocated before it (here seed 4 of
    80 iterations met a singular system on the Zen 3 EPYC, and came out otherwise before the fix)."""
    options = TrainingOptions(lbfgs_iterations=80, validation_folds=0, seed=4)
    first = train(small_dataset, options=options)
    litter = [np.empty(int(n)) for n in np.random.default_rng(1).integers(1, 50_000, 50)]
    litter += [torch.empty(int(n), dtype=torch.float64) for n in np.random.default_rng(2).integers(1, 5_000, 50)]
    again = train(small_dataset, options=options)
    np.testing.assert_array_equal(again.theta, first.theta)
    assert len(litter) == 100


def test_a_training_that_diverges_is_a_training_error_not_a_bad_output_range(monkeypatch, small_dataset):
    """The network's output range is fitted after the finite check: NaN weights are named as what they are."""
    import pgnn_ffw_ros.core.training as training

    real = training._train_network

    def diverged(*args, **kwargs):
        theta, network, final, stats = real(*args, **kwargs)
        with torch.no_grad():
            network.output_layer.weight.fill_(float("nan"))
        return theta, network, final, stats

    monkeypatch.setattr(training, "_train_network", diverged)
    with pytest.raises(TrainingError, match="non-finite parameters"):
        training.train_once(small_dataset, options=TrainingOptions(lbfgs_iterations=3, validation_folds=0))
