# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Plant simulation throughput, open and closed loop, against the same loop written plainly.

    python benchmarks/bench_plant.py [--smoke]

The package simulates eq. (23) with :meth:`StribeckPlant.stepper` (Python
floats, a safeguarded Newton step) inside :meth:`StribeckPlant.simulate` and
:func:`~pgnn_ffw_ros.core.control.simulate_loop` (the PD loop with an encoder).
The baseline, in the same run, is the same algorithm written plainly: numpy
scalar arithmetic (``np.tanh``, ``np.exp`` on ``float64``), indexing the
arrays sample by sample.  Both run on the same 10 s references at 1 kHz and
must give the same output.  Each runs 5 times, taking turns with the others,
and its fastest run counts.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import Target, emit, parser, table  # noqa: E402


def plain_step(plant, fs: float):
    """Eq. (23)'s implicit step, Newton's method on numpy scalars (the baseline)."""
    m, c1, c2, ks, alpha = plant.mass, plant.viscous_damping, plant.stribeck_damping, plant.stiffness, \
        plant.stribeck_alpha
    lin = m * fs + c1 + ks / fs

    def step(force, y_prev, v_prev):
        rhs = force - ks * y_prev + m * fs * v_prev
        v = v_prev
        for _ in range(100):
            sech = 1.0 / np.cosh(alpha * v)
            res = lin * v + (c2 - c1) * v * sech - rhs
            slope = lin + (c2 - c1) * sech * (1.0 - alpha * v * np.tanh(alpha * v))
            new = v - res / slope
            if np.abs(new - v) <= 1e-15 * (1.0 + np.abs(new)):
                v = new
                break
            v = new
        return y_prev + v / fs, v

    return step


def plain_open_loop(plant, force: np.ndarray, fs: float) -> np.ndarray:
    step, y, v = plain_step(plant, fs), np.float64(0.0), np.float64(0.0)
    out = np.empty(force.size)
    for k in range(force.size):
        y, v = step(force[k], y, v)
        out[k] = y
    return out


def plain_closed_loop(plant, r, rd, ff, fs: float, kp: float, kd: float, resolution: float) -> np.ndarray:
    step = plain_step(plant, fs)
    y, v, v_m = np.float64(r[0]), np.float64(0.0), np.float64(0.0)
    y_m = np.floor(r[0] / resolution + 0.5) * resolution
    r_prev, rd_prev = r[0], 0.0
    out = np.empty(r.size)
    for k in range(r.size):
        u = ff[k] + kp * (r_prev - y_m) + kd * (rd_prev - v_m)
        r_prev, rd_prev = r[k], rd[k]
        y, v = step(u, y, v)
        measured = np.floor(y / resolution + 0.5) * resolution
        v_m, y_m = (measured - y_m) * fs, measured
        out[k] = y
    return out


def _rates(functions: dict, n: int, repeat: int) -> dict:
    """Samples/s (the best of ``repeat`` runs) and the output of each function; they take turns.

    In turns, the package and its baseline see the same stretch of a noisy
    machine, so that a slow second hits both rather than one.
    """
    best, out = {k: np.inf for k in functions}, {}
    for _ in range(repeat):
        for name, fn in functions.items():
            t = time.perf_counter()
            out[name] = fn()
            best[name] = min(best[name], time.perf_counter() - t)
    return {k: (n / best[k], out[k]) for k in functions}


def main(argv=None) -> list[Target]:
    args = parser(__doc__).parse_args(argv)
    from pgnn_ffw_ros.core.control import FeedbackGains, MeasurementModel, pd_gains, simulate_loop
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    fs, plant = 1000.0, StribeckPlant()
    n = 2000 if args.smoke else 10_000
    t = np.arange(n) / fs
    r = 0.25 * (1 - np.cos(2 * np.pi * 3 * t / t[-1]))  # three moves out and back, through zero velocity
    d = discrete_derivatives(r, fs, 1)
    force = plant.inverse(r, fs)
    gains = pd_gains(plant.mass, 20.0)
    resolution = 1e-6
    repeat = 1 if args.smoke else 5
    loop = lambda: simulate_loop(plant, r, d[1], force, fs, gains=FeedbackGains(kp=gains.kp, kd=gains.kd),  # noqa
                                 measurement=MeasurementModel(encoder_resolution=resolution)).y
    runs = _rates({"open": lambda: plant.simulate(force, fs),
                   "plain open": lambda: plain_open_loop(plant, force, fs),
                   "closed": loop,
                   "plain closed": lambda: plain_closed_loop(plant, r, d[1], force, fs, gains.kp, gains.kd,
                                                             resolution)}, n, repeat)
    (open_rate, y_open), (plain_open_rate, y_plain) = runs["open"], runs["plain open"]
    (closed_rate, y_closed), (plain_closed_rate, y_plain_closed) = runs["closed"], runs["plain closed"]
    agree_open = float(np.max(np.abs(y_open - y_plain)))
    agree_closed = float(np.max(np.abs(y_closed - y_plain_closed)))
    rows = [["open loop", f"{plain_open_rate:,.0f}", f"{open_rate:,.0f}", f"{open_rate / plain_open_rate:.1f}×",
             f"{agree_open:.1e}"],
            ["closed loop (PD, 1 µm encoder)", f"{plain_closed_rate:,.0f}", f"{closed_rate:,.0f}",
             f"{closed_rate / plain_closed_rate:.1f}×", f"{agree_closed:.1e}"]]
    print(table(["mode", "plain numpy-scalar loop [samples/s]", "package [samples/s]", "ratio",
                 "max abs Δy [m]"], rows))
    return [Target("plant ≥ 2e5 samples/s, open loop", f"{open_rate:,.0f} /s ({open_rate / plain_open_rate:.1f}× "
                   "the plain loop)", open_rate >= 2e5),
            Target("plant ≥ 2e5 samples/s, closed loop", f"{closed_rate:,.0f} /s "
                   f"({closed_rate / plain_closed_rate:.1f}× the plain loop)", closed_rate >= 2e5),
            Target("plant: the package and the plain loop agree", f"max abs Δy {max(agree_open, agree_closed):.1e} m",
                   max(agree_open, agree_closed) <= 1e-9)]


if __name__ == "__main__":
    sys.exit(emit(main))
