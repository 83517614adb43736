# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures, and one ROS_DOMAIN_ID per test session so DDS tests never cross-talk."""

import multiprocessing
import os
import random
import sys
import threading

import numpy as np
import pytest
from background import BackgroundCommands

# A private domain for this session (ROS allows 0-101 for the default port range);
# set before any rclpy import so every context and subprocess inherits it.
if "PGNN_TEST_DOMAIN_ID" not in os.environ:
    os.environ["PGNN_TEST_DOMAIN_ID"] = str(random.SystemRandom().randint(20, 100))
os.environ["ROS_DOMAIN_ID"] = os.environ["PGNN_TEST_DOMAIN_ID"]
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

# The suite computes as the package's processes do (and ``pgnn-ffw``'s main, called here in-process, would set
# it halfway through): one torch thread unless the environment sets the count.
from pgnn_ffw_ros.threads import one_torch_thread  # noqa: E402

one_torch_thread()

#: Seeds of the claims on the paper's and the inside-X data.  `pgnn-ffw reproduce` reports 5; the suite
#: asserts on the first 3, as the trainings are most of its CPU time on two cores.
CLAIMS_SEEDS = 3
#: Seeds of the hard case (springs) and of region auto: the claims there hold in every seed.
HARD_CASE_SEEDS = 2
#: Where the θ profiles hold each coefficient, as fractions of ‖θ_model‖: one side, where reproduce goes ±10%
#: and ±20%; there J_P's rise at −10% and +10% agreed within 0.5% on every coefficient, J_LS's stayed flat.
PROFILE_OFFSETS = (0.1,)


@pytest.fixture(scope="session")
def paper_data():
    from pgnn_ffw_ros.scenario import paper_dataset

    return paper_dataset()


@pytest.fixture(scope="session")
def small_dataset():
    """Three short references of the paper's plant: quick to train on."""
    from pgnn_ffw_ros.core.data import Dataset, Trajectory
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.core.references import back_and_forth

    fs = 200.0
    plant = StribeckPlant()
    trajs = []
    for j, (p, v) in enumerate([(0.3, 0.4), (0.5, 0.8), (0.4, 0.6)]):
        r = back_and_forth(p, v, 2.0, 20.0, 300.0, fs, dwell=0.05)
        trajs.append(Trajectory(str(j), np.arange(r.size) / fs, r, plant.inverse(r, fs)))
    return Dataset(trajs, fs, source="small")


#: The costs of the session's trained models (``trained_models``).
MODEL_COSTS = ("model", "p")
#: Trains them, in a process of its own that the session starts as it starts (``_MODELS``): the first test to
#: need them comes a minute or two later, and nothing waits for the 10 s of the J_P training.
TRAIN_MODELS = f"""
import sys
from pathlib import Path

from pgnn_ffw_ros.threads import one_torch_thread

one_torch_thread()  # as the suite and the package's processes compute
from pgnn_ffw_ros.core.model_file import save_model
from pgnn_ffw_ros.core.training import TrainingOptions, train
from pgnn_ffw_ros.scenario import paper_dataset

data = paper_dataset()
for cost in {MODEL_COSTS!r}:
    save_model(train(data, options=TrainingOptions(cost=cost, seed=0)), Path(sys.argv[1]) / f"{{cost}}.safetensors")
"""


@pytest.fixture(scope="session")
def trained_models():
    """A model-only and a J_P filter on the paper's dataset (seed 0), as model files."""
    run = _MODELS.result("trained_models")
    assert run.returncode == 0, run.output()
    return {cost: run.out / f"{cost}.safetensors" for cost in MODEL_COSTS}


@pytest.fixture(scope="session")
def stiff_axis_recording(tmp_path_factory):
    """A JointState bag: three moves with rests of a stiff, lightly rubbing axis at 250 Hz, closed loop, 1 µm encoder.

    The physics model (r, dr, d2r) is nearly the whole plant: what is left is mostly the encoder's noise through
    the derivatives, and J_P's network does 3.2 times the model alone's held-out error (seed 0), so training
    drops it.
    """
    from pgnn_ffw_ros.core.control import MeasurementModel, pd_gains, simulate_loop
    from pgnn_ffw_ros.core.data import write_recording_bag
    from pgnn_ffw_ros.core.plant import StribeckPlant
    from pgnn_ffw_ros.core.references import point_to_point
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    fs = 250.0
    plant = StribeckPlant(mass=3.6, viscous_damping=9.0, stribeck_damping=1.5, stribeck_alpha=280.0, stiffness=84.0)
    x, parts = 0.0, [np.zeros(125)]
    for d in (0.06, -0.09, 0.05):
        seg = point_to_point(d, 0.05, 0.2, 2.0, 30.0, fs, start_position=x, rest_before=0.0, rest_after=1.2)
        parts.append(seg[1:])
        x = seg[-1]
    x = np.concatenate(parts)
    loop = simulate_loop(plant, x, discrete_derivatives(x, fs, 1)[1], np.zeros_like(x), fs, gains=pd_gains(3.6, 9.7),
                         measurement=MeasurementModel(encoder_resolution=1e-6))
    bag = tmp_path_factory.mktemp("stiff_axis") / "recording"
    write_recording_bag(bag, 1_797_000_000 * 10**9 + np.arange(x.size, dtype=np.int64) * 4_000_000, ["j"],
                        loop.y_measured[:, None], loop.v_measured[:, None], loop.effort_measured[:, None])
    return bag


@pytest.fixture(scope="session")
def small_csv(tmp_path_factory, small_dataset):
    from pgnn_ffw_ros.core.data import write_dataset

    p = tmp_path_factory.mktemp("data") / "small.csv"
    write_dataset(small_dataset, p)
    return p


def _claims_jobs():
    from pgnn_ffw_ros.study import HARD_METHODS, INSIDE_METHODS, METHODS, Job

    by_key = {m.key: m for m in METHODS + INSIDE_METHODS + HARD_METHODS}
    seeds, hard_seeds = range(CLAIMS_SEEDS), range(HARD_CASE_SEEDS)
    jobs = [Job(by_key["model"], 0), Job(by_key["pinf"], 0), Job(by_key["p"], 0, linear=True)]
    jobs += [Job(by_key["p"], s) for s in seeds]
    jobs += [Job(by_key["model"], 0, dataset="inside"), Job(by_key["region"], 0, dataset="inside", linear=True)]
    jobs += [Job(by_key[k], s, dataset="inside") for k in ("region", "p", "ls") for s in seeds]
    jobs += [Job(by_key["model"], 0, dataset="inside", stiffness=100.0)]
    jobs += [Job(by_key[k], s, dataset="inside", stiffness=100.0) for k in ("region", "p", "p0") for s in hard_seeds]
    jobs += [Job(by_key["auto"], s, dataset="inside", stiffness=ks) for ks in (0.0, 10.0, 100.0, 1000.0)
             for s in hard_seeds]
    jobs += [Job(by_key["model"], 0, dataset="inside", stiffness=ks) for ks in (10.0, 1000.0)]
    return jobs


def _background_worker() -> None:
    """One torch thread, at a low priority: the other tests run meanwhile and keep their timing."""
    from pgnn_ffw_ros.study.runner import one_thread

    one_thread()
    os.nice(10)


def _train_claims():
    from concurrent.futures import ProcessPoolExecutor

    from pgnn_ffw_ros.study import run_jobs
    from pgnn_ffw_ros.study.runner import run_profiles

    # Spawned, not forked: a worker forked while another thread starts a test's subprocess would inherit
    # that subprocess's pipe and hold it open until the trainings end (a 33 s run waited 157 s for EOF).
    with ProcessPoolExecutor(max_workers=2, initializer=_background_worker,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        runs = run_jobs(_claims_jobs(), 2, pool=pool)
        profiles = {cost: prof for (cost, _, _), prof in zip(
            (("ls", 0.0, ""), ("p", 0.01, "")),
            run_profiles((("ls", 0.0, ""), ("p", 0.01, "")), quick=False, offsets=PROFILE_OFFSETS, workers=2,
                         pool=pool))}
    out = {(r["key"], r["dataset"], r["stiffness"], r["linear"], r["seed"]): r for r in runs}
    out["profiles"] = profiles
    return out


class _Background(threading.Thread):
    """Runs a function in a thread and hands its result (or its exception) to whoever joins."""

    def __init__(self, function):
        super().__init__(name="claims trainings", daemon=True)
        self._function, self._result, self._error = function, None, None

    def run(self):
        try:
            self._result = self._function()
        except BaseException as exc:  # re-raised in the fixture
            self._error = exc

    def result(self):
        self.join()
        if self._error is not None:
            raise self._error
        return self._result


_CLAIMS: dict = {}
_COMMANDS = BackgroundCommands()
_MODELS = BackgroundCommands()  # a queue of its own: the commands before it take minutes


def _background_names(item) -> list[str]:
    """The background commands (test/background.py) that a test waits for."""
    commands = getattr(getattr(item, "module", None), "BACKGROUND_COMMANDS", {})
    return [name for name in getattr(item, "fixturenames", ()) if name in commands]


def pytest_collection_modifyitems(session, config, items):
    """Last, in their order: the tests of background commands, then of the claims.

    Every other test overlaps the commands and the trainings that these tests wait for.
    """
    items.sort(key=lambda item: (2 if "claims" in getattr(item, "fixturenames", ()) else
                                 1 if _background_names(item) else 0))


def pytest_collection_finish(session):
    """Start the claims' trainings and the background commands that the selected tests need."""
    if any("claims" in getattr(item, "fixturenames", ()) for item in session.items):
        _CLAIMS["trainings"] = _Background(_train_claims)
        _CLAIMS["trainings"].start()
    for item in session.items:
        for name in _background_names(item):
            _COMMANDS.add(name, item.module.BACKGROUND_COMMANDS[name])
    if any("trained_models" in getattr(item, "fixturenames", ()) for item in session.items):
        _MODELS.add("trained_models", lambda out: [sys.executable, "-c", TRAIN_MODELS, out])
    _COMMANDS.start()
    _MODELS.start()


def pytest_sessionfinish(session, exitstatus):
    """End a command still running (a session interrupted, or a test that failed before waiting for it)."""
    for commands in (_COMMANDS, _MODELS):
        kept = commands.stop(keep_outputs=exitstatus != 0)
        if kept is not None:
            print(f"\nthe background commands' outputs (logs, recordings, models) are kept in {kept}",
                  file=sys.stderr)


@pytest.fixture(scope="session")
def background_commands():
    """The session's background commands: ``background_commands.result(name)`` waits for one."""
    return _COMMANDS


@pytest.fixture(scope="session")
def claims():
    """Every configuration the claims tests assert on, trained once, in a pool of two one-thread workers.

    Keyed by (method key, dataset, stiffness, linear, seed); the θ profiles of J_LS and J_P under
    "profiles".  The jobs are the study's own (pgnn_ffw_ros.study.runner), so the claims are about what
    `pgnn-ffw reproduce` reports.  They start in the background when the session starts (low priority),
    and this fixture waits for them.
    """
    trainings = _CLAIMS.get("trainings") or _Background(_train_claims)
    if not trainings.is_alive() and trainings.ident is None:
        trainings.start()
    return trainings.result()
