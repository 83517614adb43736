# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""A rotary joint under gravity: closed-loop recording → J_P → tracking, with and without the gravity basis.

    python examples/rotary_joint.py [--out DIR] [--quick]

A robot joint (inertia 0.05 kg·m², viscous and Stribeck friction) carries a
load whose gravity is ``G sin(q + φ)`` with ``G = 2 N·m`` and ``φ = 0.3 rad``
(``StribeckPlant.gravity``, ``gravity_angle``).  A 10 Hz PD loop at 1 kHz
runs it through eight back-and-forth swings of 0.5–2.5 rad between rests (the
package's excitation, as reference_node plays it), with a 16-bit encoder and
5 mN·m of effort noise, and the loop's measured position and effort are written as a
``sensor_msgs/JointState`` bag, as joint_state_broadcaster would publish them.
J_P trains on that bag (the package's defaults) twice: with the default basis
``r, dr, d2r``, which cannot express gravity, and with
``dr, d2r, sin(r), cos(r)``, where ``θ_s sin r + θ_c cos r = G sin(r + φ)``;
the physics model alone is fitted on the second basis too.
Each filter then gives the feedforward of two references the loop did not
see, one like the training swings and one larger, faster and from another
start, and the table gives the loop's RMS tracking error with each, beside
feedback alone.  ``--quick`` trains less (a smoke run; its figures are not the
README's).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pgnn_ffw_ros import ExcitationOptions, FeedbackGains, MeasurementModel, StribeckPlant, TrainingOptions, \
    discrete_derivatives, excitation, read_dataset, simulate_loop, train
from pgnn_ffw_ros.core.control import pd_gains
from pgnn_ffw_ros.core.data import write_recording_bag
from pgnn_ffw_ros.threads import one_torch_thread

FS = 1000.0
JOINT = StribeckPlant(mass=0.05, viscous_damping=0.1, stribeck_damping=2.0, stribeck_alpha=20.0, gravity=2.0,
                      gravity_angle=0.3)
MEASUREMENT = MeasurementModel(encoder_resolution=2 * np.pi / 2 ** 16, effort_noise_std=5e-3, noise_seed=1)
GRAVITY_BASIS = ("dr", "d2r", "sin(r)", "cos(r)")
#: The filters compared: (label, cost, basis).
FILTERS = [("J_P, default basis", "p", ("r", "dr", "d2r")), ("J_P, gravity basis", "p", GRAVITY_BASIS),
           ("model alone, gravity basis", "model", GRAVITY_BASIS)]


def swings(seed: int, moves: int, *, distance: tuple[float, float], velocity: tuple[float, float],
           acceleration: tuple[float, float]) -> np.ndarray:
    """``moves`` back-and-forth swings from 0 rad with rests, as reference_node's excitation draws them."""
    jerk, snap = tuple(50 * a for a in acceleration), tuple(1000 * a for a in acceleration)
    options = ExcitationOptions(moves=moves, distance=distance, velocity=velocity, acceleration=acceleration,
                                jerk=jerk, snap=snap, dwell=0.3, rest=0.5, seed=seed)
    return excitation(options, FS)


def velocity_of(r: np.ndarray) -> np.ndarray:
    """The reference's velocity as the package takes it (eq. 3), for the loop's feedback."""
    return discrete_derivatives(r, FS, 1)[1]


def track(gains: FeedbackGains, r: np.ndarray, feedforward: np.ndarray | None = None) -> float:
    """The loop's RMS tracking error [rad] on ``r`` with ``feedforward`` (none: feedback alone)."""
    f = np.zeros_like(r) if feedforward is None else feedforward
    return simulate_loop(JOINT, r, velocity_of(r), f, FS, gains=gains, measurement=MEASUREMENT).report()["rms"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("rotary_joint"), help="where the recording goes")
    parser.add_argument("--quick", action="store_true", help="train less (a smoke run)")
    args = parser.parse_args(argv)
    # As pgnn-ffw and the nodes do: torch's pool would take every core for these small networks, and on a
    # loaded machine its threads spin for one another (in the test suite, 259 s of CPU in place of 36 s).
    one_torch_thread()
    args.out.mkdir(parents=True, exist_ok=True)
    gains = pd_gains(JOINT.mass, 10.0)

    training = swings(1, 8, distance=(0.5, 2.5), velocity=(0.5, 3.0), acceleration=(10.0, 20.0))
    loop = simulate_loop(JOINT, training, velocity_of(training), np.zeros_like(training), FS, gains=gains,
                         measurement=MEASUREMENT)
    bag = args.out / "recording"
    if bag.exists():
        sys.exit(f"{bag} exists; give another --out")
    stamps = 1_700_000_000_000_000_000 + np.arange(training.size) * int(1e9 / FS)
    write_recording_bag(bag, stamps, ["joint"], loop.y_measured[:, None], loop.v_measured[:, None],
                        loop.effort_measured[:, None])
    data = read_dataset(bag)
    print(f"recorded {data.n_samples} samples in {len(data)} trajectories into {bag}")

    references = {"similar": swings(2, 4, distance=(0.5, 2.0), velocity=(0.5, 2.0), acceleration=(10.0, 15.0)),
                  "dissimilar": swings(3, 4, distance=(2.5, 3.5), velocity=(3.0, 4.0), acceleration=(25.0, 30.0))
                  - 1.0}
    rows = [("feedback alone", "", {name: track(gains, r) for name, r in references.items()})]
    extra = {"lbfgs_iterations": 60, "max_iterations": 300} if args.quick else {}
    for label, cost, basis in FILTERS:
        model = train(data, options=TrainingOptions(cost=cost, basis=basis, seed=0, **extra))
        for warning in model.metadata.get("warnings", []):
            print(f"{label}: warning: {warning}")
        theta = ", ".join(f"{k} {v:.4g}" for k, v in model.theta_by_name.items())
        errors = {name: track(gains, r, model(r, sample_rate=FS).f) for name, r in references.items()}
        rows.append((label, theta, errors))
    print("\n| feedforward | θ | RMS error, similar [rad] | RMS error, dissimilar [rad] |\n|---|---|---|---|")
    for label, theta, errors in rows:
        print(f"| {label} | {theta} | {errors['similar']:.2e} | {errors['dissimilar']:.2e} |")
    print(f"\nthe joint: inertia {JOINT.mass} kg·m², gravity {JOINT.gravity} N·m at φ = {JOINT.gravity_angle} rad, so "
          f"θ_sin = {JOINT.gravity * np.cos(JOINT.gravity_angle):.4g} and "
          f"θ_cos = {JOINT.gravity * np.sin(JOINT.gravity_angle):.4g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
