# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""The Stribeck plant (eq. 23): exact inverse, forward simulation, linear special case."""

import numpy as np
import pytest

from pgnn_ffw_ros.core.errors import OptionError
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.references import back_and_forth
from pgnn_ffw_ros.core.signals import discrete_derivatives

FS = 1000.0


@pytest.fixture(scope="module")
def reference():
    return back_and_forth(1.0, 0.6, 1.5, 15.0, 200.0, FS)


def test_paper_defaults():
    p = StribeckPlant()
    assert (p.mass, p.viscous_damping, p.stribeck_damping, p.stribeck_alpha) == (5.0, 1.0, 20.0, 20.0)
    np.testing.assert_array_equal(p.linear_coefficients, [0.0, 1.0, 5.0])


def test_inverse_is_equation_23(reference):
    p = StribeckPlant()
    f = p.inverse(reference, FS)
    d = discrete_derivatives(reference, FS, 2)
    expected = 5 * d[2] + 1 * d[1] + 19 * d[1] / np.cosh(20 * d[1])
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12)


JOINT = StribeckPlant(mass=0.05, viscous_damping=0.1, stribeck_damping=2.0, gravity=2.0, gravity_angle=0.3)


@pytest.mark.parametrize("plant", [StribeckPlant(), StribeckPlant(stribeck_damping=1.0),
                                   StribeckPlant(stiffness=50.0), StribeckPlant(stribeck_alpha=0.0),
                                   StribeckPlant(cogging_amplitude=0.5, cogging_period=0.2), JOINT])
def test_simulating_the_exact_inverse_reproduces_the_reference(reference, plant):
    f = plant.inverse(reference, FS)
    y = plant.simulate(f, FS, initial_position=reference[0])
    assert np.max(np.abs(y - reference)) < 1e-9


def test_a_rotary_joints_gravity_is_g_sin_of_the_angle_plus_phi(reference):
    """A rotary joint: eq. (23) with m the inertia, plus G sin(y + φ), G = m g l."""
    f = JOINT.inverse(reference, FS)
    d = discrete_derivatives(reference, FS, 2)
    expected = 0.05 * d[2] + 0.1 * d[1] + 1.9 * d[1] / np.cosh(20 * d[1]) + 2.0 * np.sin(reference + 0.3)
    np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-12)
    # Held by the torque gravity asks for, it stays at 0; left alone, it swings down and settles at −φ.
    hold = JOINT.simulate(np.full(500, 2.0 * np.sin(0.3)), FS)
    assert np.max(np.abs(hold)) < 1e-12
    fall = JOINT.simulate(np.zeros(20_000), FS)
    assert np.all(np.diff(fall[:100]) < 0) and abs(fall[-1] + 0.3) < 1e-3


def test_linear_plant_is_a_linear_system():
    """With c₂ = c₁, superposition holds: y(f₁ + f₂) = y(f₁) + y(f₂)."""
    p = StribeckPlant(stribeck_damping=1.0)
    rng = np.random.default_rng(0)
    f1, f2 = rng.standard_normal(200), rng.standard_normal(200)
    np.testing.assert_allclose(p.simulate(f1 + f2, FS), p.simulate(f1, FS) + p.simulate(f2, FS), atol=1e-12)
    assert np.max(np.abs(p.nonlinearity(np.linspace(-2, 2, 9)))) == 0.0


def test_friction_curve_limits():
    p = StribeckPlant()
    v = np.array([1e-6, 2.0])
    # near zero speed the damping is c₂, at high speed it is c₁
    np.testing.assert_allclose(p.friction(v)[0] / v[0], 20.0, rtol=1e-6)
    np.testing.assert_allclose(p.friction(v)[1] / v[1], 1.0, rtol=1e-12)
    assert np.isfinite(p.friction(np.array([1e6]))).all()  # no cosh overflow


@pytest.mark.parametrize("kw", [{"mass": 0.0}, {"mass": float("nan")}, {"stribeck_alpha": -1.0}])
def test_bad_parameters(kw):
    with pytest.raises(OptionError):
        StribeckPlant(**kw)


def test_implicit_step_must_be_solvable():
    with pytest.raises(OptionError, match="no unique solution"):
        StribeckPlant(mass=0.001, stribeck_damping=1e4).simulate(np.ones(3), 1.0)


def test_simulation_in_pieces_equals_one_run(reference):
    p = StribeckPlant()
    f = p.inverse(reference, FS)
    whole = p.simulate(f, FS)
    y1, v1 = p.simulate(f[:700], FS, return_velocity=True)
    y2 = p.simulate(f[700:], FS, initial_position=y1[-1], initial_velocity=v1[-1])
    np.testing.assert_allclose(np.concatenate([y1, y2]), whole, rtol=0, atol=1e-12)
