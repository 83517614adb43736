# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Datasets from JointState recordings: cutting a machine's log into moves, and every bad bag refused in one line."""

import re
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from pgnn_ffw_ros.core.control import MeasurementModel, pd_gains, simulate_loop
from pgnn_ffw_ros.core.data import BagWriter, DatasetOptions, read_dataset, write_dataset, write_recording_bag
from pgnn_ffw_ros.core.data.bag_format import JOINT_STATE, TRAJECTORY, _typestore
from pgnn_ffw_ros.core.errors import DatasetError
from pgnn_ffw_ros.core.plant import StribeckPlant
from pgnn_ffw_ros.core.references import ExcitationOptions, excitation
from pgnn_ffw_ros.core.signals import discrete_derivatives

FS = 1000.0
T0 = 1_797_000_000 * 1_000_000_000  # an epoch stamp, as joint_state_broadcaster writes it


@pytest.fixture(scope="module")
def machine():
    """Three excitation moves through the closed loop with a 1 µm encoder: what a machine records."""
    x = excitation(ExcitationOptions(moves=3, seed=5), FS)
    loop = simulate_loop(StribeckPlant(), x, discrete_derivatives(x, FS, 1)[1], np.zeros_like(x), FS,
                         gains=pd_gains(5.0, 5.0), measurement=MeasurementModel(encoder_resolution=1e-6))
    return x, loop


def _bag(tmp_path, machine, *, stamps=None, names=("joint",), effort=True, topic="joint_states", name="bag"):
    x, loop = machine
    n = x.size
    stamps = T0 + np.arange(n, dtype=np.int64) * 1_000_000 if stamps is None else stamps
    cols = len(names)
    pos = np.tile(loop.y_measured[:, None], (1, cols))
    write_recording_bag(tmp_path / name, stamps, list(names), pos, np.tile(loop.v_measured[:, None], (1, cols)),
                        np.tile(loop.effort_measured[:, None], (1, cols)) if effort else None, topic=topic)
    return tmp_path / name


def test_a_recording_is_cut_into_its_moves_at_the_rests(tmp_path, machine):
    ds = read_dataset(_bag(tmp_path, machine))
    assert len(ds) == 3 and ds.sample_rate == pytest.approx(FS)
    assert ds.preprocessing["layout"] == "recording" and ds.preprocessing["joint"] == "joint"
    x, loop = machine
    for tr in ds.trajectories:  # each move starts and ends at rest, with half a rest kept on either side
        assert np.ptp(tr.r[:50]) < 2e-5 and np.ptp(tr.r[-50:]) < 2e-5 and tr.trajectory_id.startswith("joint@")
    assert sum(len(tr) for tr in ds.trajectories) < x.size  # the long rests are left out
    whole = read_dataset(tmp_path / "bag", options=DatasetOptions(split_at_rest=None))
    assert len(whole) == 1 and len(whole.trajectories[0]) == x.size


@pytest.mark.parametrize("storage,mode", [("sqlite3", "MESSAGE"), ("sqlite3", "FILE"), ("mcap", "MESSAGE"),
                                          ("mcap", "STORAGE")])
def test_a_compressed_recording_reads_as_the_same_recording_uncompressed(tmp_path, machine, storage, mode):
    """As ``ros2 bag record --compression-mode message|file --compression-format zstd`` or MCAP's chunk
    compression writes it: the same trajectories, sample for sample."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    x, loop = machine
    ts = _typestore()
    T = ts.types
    writer = Writer(tmp_path / "compressed", version=9, storage_plugin=getattr(StoragePlugin, storage.upper()))
    writer.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    with writer:
        connection = writer.add_connection("/joint_states", JOINT_STATE, typestore=ts)
        for k in range(x.size):
            stamp = T0 + k * 1_000_000
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp // 10**9,
                                                                                     nanosec=stamp % 10**9),
                                              frame_id="")
            msg = T[JOINT_STATE](header=header, name=["joint"], position=loop.y_measured[k:k + 1],
                                 velocity=loop.v_measured[k:k + 1], effort=loop.effort_measured[k:k + 1])
            writer.write(connection, stamp, ts.serialize_cdr(msg, JOINT_STATE))
    compressed, plain = read_dataset(tmp_path / "compressed"), read_dataset(_bag(tmp_path, machine))
    assert len(compressed) == len(plain) == 3
    for a, b in zip(compressed.trajectories, plain.trajectories):
        assert np.array_equal(a.r, b.r) and np.array_equal(a.f, b.f) and np.array_equal(a.t, b.t)


def test_the_topic_matches_with_or_without_its_slash(tmp_path, machine):
    assert len(read_dataset(_bag(tmp_path, machine, topic="/joint_states"))) == 3


def test_jittered_stamps_are_accepted_at_the_loops_whole_rate(tmp_path, machine):
    """The median interval of jittered stamps is off the rate by ~1e-4, and a model trained at 999.909 Hz
    refused every 1 kHz reference: the rate is the least-squares fit, a whole number of Hz where it is one."""
    x, _ = machine
    rng = np.random.default_rng(0)
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000 + rng.integers(-50_000, 50_000, x.size)  # ±5%
    assert np.median(np.diff(stamps)) != 1_000_000
    ds = read_dataset(_bag(tmp_path, machine, stamps=stamps, name="jitter"))
    assert len(ds) == 3 and ds.sample_rate == 1000.0
    # the same samples on exact stamps: the same physics, to within what the jitter's rounding costs
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    exact = read_dataset(_bag(tmp_path, machine, name="exact"))
    theta = [train(d, options=TrainingOptions(cost="model")).theta_by_name for d in (ds, exact)]
    assert theta[0]["d2r"] == pytest.approx(theta[1]["d2r"], rel=1e-2)


def test_messages_stamped_0_among_stamped_ones_are_left_out_and_all_unstamped_take_their_bag_times(
        tmp_path, machine):
    """A simulation's broadcaster stamps 0 until its clock runs; the recorder logs on the wall clock."""
    x, loop = machine
    sim = np.arange(x.size, dtype=np.int64) * 1_000_000  # sim time from 0
    wall = T0 + 123_456_789 + sim
    headers = sim.copy()
    headers[:5] = 0
    reads = []
    for name, h in (("sim", headers), ("unstamped", np.zeros_like(sim))):
        write_recording_bag(tmp_path / name, h, ["joint"], loop.y_measured[:, None], loop.v_measured[:, None],
                            loop.effort_measured[:, None], bag_times_ns=wall)
        reads.append(read_dataset(tmp_path / name))
    sim_ds, unstamped = reads
    assert sim_ds.sample_rate == 1000.0 and len(sim_ds) == 3
    assert any(note.startswith("left out 5 message(s) stamped 0 among stamped ones (the first: ")
               and "message 0" in note for note in sim_ds.preprocessing["notes"])
    assert unstamped.sample_rate == 1000.0 and len(unstamped) == 3
    assert any(note.startswith("no message is stamped") for note in unstamped.preprocessing["notes"])
    for a, b in zip(sim_ds.trajectories[1:], unstamped.trajectories[1:]):  # the first starts 5 samples later
        np.testing.assert_array_equal(a.r, b.r)


def test_a_continuous_joints_wrapped_angle_is_unwrapped(tmp_path, machine):
    """A driver that wraps a rotary joint to [-π, π): each wrap would be a velocity of 2π·f_s."""
    from pgnn_ffw_ros.core.data.recording import unwrap_turns

    x, loop = machine
    angle = (loop.y_measured - loop.y_measured[0]) * (10.0 / np.ptp(loop.y_measured))  # 10 rad: over a turn
    wrapped = (angle + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(np.diff(wrapped))) > np.pi
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    read = []
    for name, p in (("angle", angle), ("wrapped", wrapped)):
        write_recording_bag(tmp_path / name, stamps, ["joint"], p[:, None], None, loop.effort_measured[:, None])
        read.append(read_dataset(tmp_path / name))
    (a, b) = read
    assert len(a) == len(b) >= 1
    for ta, tb in zip(a.trajectories, b.trajectories):
        np.testing.assert_allclose(tb.r, ta.r, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(tb.f, ta.f)
    assert any(note.startswith("unwrapped ") for note in b.preprocessing["notes"])
    assert not any(note.startswith("unwrapped ") for note in a.preprocessing["notes"])
    # a linear axis's glitch is no wrap: more than a turn of span, or no jump of half a turn
    line = np.linspace(0.0, 7.0, 100)
    line[50] += 4.0
    assert unwrap_turns(line)[1] == 0 and unwrap_turns(np.linspace(-3.0, 3.0, 100))[1] == 0


@pytest.mark.parametrize("rate", [1000.0, 1e9 / 1_500_000, 1000.3])
def test_the_recorded_rate_is_the_fit_of_the_stamps(rate):
    from pgnn_ffw_ros.core.data.recording import _grid_steps, recorded_rate

    rng = np.random.default_rng(3)
    n, period = 20_000, 1e9 / rate
    stamps = T0 + np.round(np.arange(n) * period + rng.normal(0, 0.03 * period, n)).astype(np.int64)
    stamps = np.delete(stamps, [5000, 5001])  # two missing samples
    stamps[10_000:] += 7 * 10**9  # and a pause of 7 s, whose length is no whole number of periods
    _, steps, rounded, back = _grid_steps(stamps, DatasetOptions(), "x")
    fitted = recorded_rate(stamps, steps, max_gap=5.0)
    assert rounded.size == 0 and back.size == 0 and steps[4999] == 3
    if rate == 1000.0:
        assert fitted == 1000.0
    else:  # not taken for a whole number of Hz, and within 1e-6 (RATE_RTOL) of the truth
        assert fitted != round(fitted) and fitted == pytest.approx(rate, rel=5e-7)


def test_a_late_sample_is_taken_as_missing_and_a_moved_grid_is_rounded(tmp_path, machine):
    """A control loop that ran late stamps one sample 45% of a period late; a clock step moves the grid."""
    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    late = [900, 2300, 4100]
    stamps[late] += 450_000
    ds = read_dataset(_bag(tmp_path, machine, stamps=stamps, name="late"))
    assert ds.sample_rate == 1000.0 and len(ds) == 3
    assert any(note.startswith("took 3 sample(s) stamped more than 25% of a period off the grid") for note in
               ds.preprocessing["notes"])
    assert any("filled 3 missing or non-finite sample(s)" in note for note in ds.preprocessing["notes"])
    # filled from its neighbours: within what a cubic through a 1 µm encoder's samples can be off
    for tr in ds.trajectories:
        start = int(round(tr.t[0] * 1000.0))
        for k in late:
            if start <= k < start + len(tr):
                assert abs(tr.r[k - start] - loop.y_measured[k]) < 1e-5
    moved = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    moved[1500:] += 400_000
    ds = read_dataset(_bag(tmp_path, machine, stamps=moved, name="moved"))
    assert len(ds) == 3 and ds.sample_rate == 1000.0
    assert any(note.startswith("rounded 1 interval(s) more than 25% of a period off the grid") for note in
               ds.preprocessing["notes"])


def _dropped(tmp_path, machine, drop, name):
    """The machine's recording with the samples ``drop`` never logged."""
    x, loop = machine
    keep = np.setdiff1d(np.arange(x.size), drop)
    stamps = T0 + keep.astype(np.int64) * 1_000_000
    write_recording_bag(tmp_path / name, stamps, ["joint"], loop.y_measured[keep, None], loop.v_measured[keep, None],
                        loop.effort_measured[keep, None])
    return tmp_path / name


def test_a_recorder_that_lost_a_fifth_of_the_messages_still_gives_a_dataset_that_trains(tmp_path, machine):
    """Holes of 5 or more split rests too, and a piece of rest without a move refused the whole dataset
    (Assumption 3: its r was 0 throughout); such pieces are left out, counted."""
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    x, _ = machine
    kept = np.random.default_rng(1).random(x.size) >= 0.2
    kept[0] = True
    # with holes of up to 4 filled (max_gap 5), many of them split the recording, and its rests too
    ds = read_dataset(_dropped(tmp_path, machine, np.flatnonzero(~kept), "lossy"), options=DatasetOptions(max_gap=5.0))
    (note,) = [n for n in ds.preprocessing["notes"] if "never moves" in n]
    assert re.match(r"left out \d+ piece\(s\) in which the axis never moves", note) and "Assumption 3" in note
    assert all(np.ptp(tr.r) > 0 for tr in ds.trajectories)
    model = train(ds, options=TrainingOptions(cost="model"))
    assert model.theta_by_name["d2r"] == pytest.approx(5.0, rel=0.02)  # StribeckPlant's mass
    # a fifth lost is more than MISSING_WARNING: the reader's warning is the model's, and the CLI prints it
    (warning,) = ds.preprocessing["warnings"]
    assert warning.startswith("20% of the samples on the grid are missing (") and "θ" in warning
    assert "never logged or not finite: a recorder that loses messages" in warning and "ran late" not in warning
    assert warning.endswith("record with a reliable subscription and a deeper queue")
    assert model.metadata["warnings"][0] == warning and "warnings" not in model.metadata["dataset"]["preprocessing"]


def test_bursts_of_lost_messages_inside_moves_leave_the_mass_of_the_low_passed_recording_whole(tmp_path, machine):
    """Each burst of 12 (more than max_gap − 1) splits a move.  The trajectory before it ends moving, where the
    auto low-pass's zero-phase filter is off over its last periods (preprocessing.EDGE_PERIODS); the one after
    it starts at the next rest, which the first differences of a stretch that is mostly motion passed at
    0.04 m/s (recording.still_samples).  Either took the mass to 4.0 or less for 5."""
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    x, loop = machine
    moving = np.flatnonzero(np.abs(loop.v) > 0.2)
    starts = moving[np.linspace(0, moving.size - 1, 8)[1:-1].astype(int)]
    ds = read_dataset(_dropped(tmp_path, machine, np.concatenate([np.arange(s, s + 12) for s in starts]), "bursts"))
    for tr in ds.trajectories:  # each starts still: under 1% of the peak velocity
        k = int(round(tr.t[0] * FS))
        assert abs(loop.v[k]) < 0.01 * np.abs(loop.v).max(), tr.trajectory_id
    assert len(ds) > 3  # the intact recording's three moves, split
    model = train(ds, options=TrainingOptions(cost="model"))
    trimmed = model.metadata["dataset"]["preprocessing"]["edge_trimmed"]
    assert trimmed["trajectories"] >= 3 and trimmed["samples"] > 0 and not trimmed["left_out"]
    assert model.theta_by_name["d2r"] == pytest.approx(5.0, rel=0.02)
    from pgnn_ffw_ros.core.selection import choices_made

    assert (f"low-pass edge: {trimmed['trajectories']} trajectory(ies) end moving and lost their last "
            f"{trimmed['samples']} samples, where the zero-phase filter is off") in choices_made(model)


def test_samples_of_a_loop_that_ran_late_are_named_as_such_in_the_warning(tmp_path, machine):
    """Every 7th sample stamped 0.4 periods late is taken as missing (14% of the grid): a loop's timing, which
    no subscription's QoS mends."""
    x, _ = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    stamps[1:-1:7] += 400_000
    ds = read_dataset(_bag(tmp_path, machine, stamps=stamps, name="late"))
    (warning,) = ds.preprocessing["warnings"]
    late = (x.size - 2 + 6) // 7
    assert warning.startswith(f"14% of the samples on the grid are missing ({late} of {x.size} within the stretches")
    assert f"{late} logged off the grid: a control loop that ran late" in warning
    assert "never logged" not in warning and "subscription" not in warning


def _lossy(tmp_path, machine, share, seed=0):
    x, _ = machine
    kept = np.random.default_rng(seed).random(x.size) >= share
    kept[0] = True
    return _dropped(tmp_path, machine, np.flatnonzero(~kept), f"lossy{share}")


def test_a_few_lost_messages_are_noted_and_a_third_lost_is_warned_of_in_one_line_per_kind(tmp_path, machine,
                                                                                          capsys):
    """Under MISSING_WARNING the filled holes are a note; a third lost cuts the recording into hundreds of
    stretches, and what each leaves out is summed, not one line each."""
    from pgnn_ffw_ros.cli import main

    few = read_dataset(_lossy(tmp_path, machine, 0.05))
    assert "warnings" not in few.preprocessing and any(n.startswith("filled ") for n in few.preprocessing["notes"])
    five = DatasetOptions(max_gap=5.0)  # holes of 5 or more split: a third lost cuts hundreds of stretches
    ds = read_dataset(_lossy(tmp_path, machine, 0.3), options=five)
    notes = ds.preprocessing["notes"]
    assert len(notes) <= 8, notes
    (dropped,) = [n for n in notes if "never rests or reverses" in n]
    assert re.match(r"dropped \d+ pieces \([\d.]+ s in all, the first at t = [\d.]+ s\)", dropped), dropped
    (moving,) = [n for n in notes if "where the axis was moving" in n]
    assert re.match(r"left out \d+ pieces, [\d.]+ s in all", moving), moving
    (warning,) = ds.preprocessing["warnings"]
    left = float(re.search(r"\(([\d.]+) s of motion left out\)", warning).group(1))
    summed = sum(float(re.search(r"([\d.]+) s in all", n).group(1)) for n in (dropped, moving))
    assert left == pytest.approx(summed, abs=2e-3)
    assert main(["train", "--dataset", str(tmp_path / "lossy0.3"), "--out", str(tmp_path / "m"), "--cost",
                 "model", "--max-gap", "5"]) == 0
    assert f"pgnn-ffw: warning: {warning}" in capsys.readouterr().err


def test_a_recorder_that_stalls_inside_each_move_is_warned_of_though_few_samples_are_lost(tmp_path, machine):
    """15 samples lost 40 into each move: under 1% of the samples, but most of the motion is left out."""
    from pgnn_ffw_ros.core.data.recording import MOTION_LEFT_OUT_WARNING

    x, _ = machine
    speed = np.abs(np.diff(x, prepend=x[0]))
    starts = np.flatnonzero((speed[1:] > 0) & (speed[:-1] == 0)) + 1  # where each move leaves its rest
    lost = np.concatenate([np.arange(s + 40, s + 55) for s in starts])
    assert lost.size < 0.01 * x.size
    ds = read_dataset(_dropped(tmp_path, machine, lost, "stalls"))
    (warning,) = ds.preprocessing["warnings"]
    left, kept = map(float, re.match(r"([\d.]+) s in which the axis was moving were left out, against ([\d.]+) s "
                                     r"kept: a trajectory starts at rest", warning).groups())
    assert left > MOTION_LEFT_OUT_WARNING * (left + kept) and "max_gap = 10 periods" in warning
    assert kept == pytest.approx(sum(len(tr) for tr in ds.trajectories) / ds.sample_rate, abs=1e-3)
    assert "warnings" not in read_dataset(_bag(tmp_path, machine)).preprocessing  # nothing lost: no warning
    assert "warnings" not in read_dataset(_dropped(tmp_path, machine, lost, "filled"),
                                          options=DatasetOptions(max_gap=20.0)).preprocessing  # filled: none


def test_half_of_the_messages_lost_is_named_in_the_refusal(tmp_path, machine):
    """The median interval is then two periods, and the intervals of one lie half a period off its grid."""
    with pytest.raises(DatasetError, match="not a sampled signal.*they lie on the grid of 1000 Hz: a recorder "
                                           "that lost half of the messages or more"):
        read_dataset(_lossy(tmp_path, machine, 0.5))
    n = machine[0].size
    with pytest.raises(DatasetError, match="on the grid of 1000 Hz.*most of the recording at half the rate"):
        read_dataset(_dropped(tmp_path, machine, np.arange(int(0.3 * n) + 1, n, 2), "restarted at 500 Hz"))
    jittered = T0 + np.rint(np.arange(machine[0].size) * 1e6
                            + np.random.default_rng(2).normal(0, 2e5, machine[0].size)).astype(np.int64)
    with pytest.raises(DatasetError, match="not a sampled signal") as refused:  # jitter, not loss: no such hint
        read_dataset(_bag(tmp_path, machine, stamps=jittered, name="jitter"))
    assert "lost half" not in str(refused.value)


def test_a_message_logged_twice_is_left_out_counted_and_a_conflicting_one_refused(tmp_path, machine):
    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    twice = np.sort(np.concatenate([np.arange(x.size), np.arange(0, x.size, 97)]))  # every 97th sample twice
    columns = [c[twice, None].copy() for c in (loop.y_measured, loop.v_measured, loop.effort_measured)]
    write_recording_bag(tmp_path / "twice", stamps[twice], ["joint"], *columns)
    ds, once = read_dataset(tmp_path / "twice"), read_dataset(_bag(tmp_path, machine))
    assert [tr.trajectory_id for tr in ds.trajectories] == [tr.trajectory_id for tr in once.trajectories]
    for a, b in zip(ds.trajectories, once.trajectories):
        np.testing.assert_array_equal(a.r, b.r)
        np.testing.assert_array_equal(a.f, b.f)
    (note,) = [n for n in ds.preprocessing["notes"] if "logged twice" in n]
    assert f"left out {np.arange(0, x.size, 97).size} sample(s)" in note
    k = int(np.flatnonzero(np.diff(stamps[twice]) == 0)[10]) + 1  # the 11th repeat now disagrees in effort
    columns[2][k] += 1.0
    write_recording_bag(tmp_path / "conflict", stamps[twice], ["joint"], *columns)
    with pytest.raises(DatasetError, match=rf"samples {k - 1} and {k} share the stamp .* but not their values"):
        read_dataset(tmp_path / "conflict")


def _delivered_late(n: int) -> np.ndarray:
    """A log order of ``n`` samples in which some were delivered after later ones: by 1, 2 and 4 periods."""
    order = np.arange(n)
    for k, late in ((500, 1), (1500, 2), (2600, 4), (2610, 1), (n - 3, 2)):
        order[k:k + late + 1] = np.roll(order[k:k + late + 1], -1)  # sample k logged after k+1 … k+late
    return order


def test_messages_delivered_late_are_put_in_stamp_order(tmp_path, machine):
    """A recorder logs in arrival order; the stamps say when each sample was taken."""
    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    order = _delivered_late(x.size)
    columns = [c[order, None] for c in (loop.y_measured, loop.v_measured, loop.effort_measured)]
    # logged in arrival order, a bag time apart each: the reader sees the header stamps step back
    write_recording_bag(tmp_path / "late", stamps[order], ["joint"], *columns, bag_times_ns=stamps)
    ds, in_order = read_dataset(tmp_path / "late"), read_dataset(_bag(tmp_path, machine))
    assert ds.sample_rate == in_order.sample_rate == 1000.0 and len(ds) == len(in_order)
    for a, b in zip(ds.trajectories, in_order.trajectories):
        assert a.trajectory_id == b.trajectory_id
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.r, b.r)
        np.testing.assert_array_equal(a.f, b.f)
    assert "put 5 sample(s) logged after later-stamped ones (a message delivered late) in stamp order" in \
        ds.preprocessing["notes"]
    assert not any("order" in note for note in in_order.preprocessing["notes"])


def test_a_message_delivered_late_and_logged_twice_is_left_out_once(machine):
    from pgnn_ffw_ros.core.data import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    logged = np.concatenate([np.arange(1003), [1000], np.arange(1003, x.size)])  # sample 1000 again, 3 late
    columns = (loop.y_measured, loop.effort_measured, loop.v_measured)
    out = segment_recording(stamps[logged], *(c[logged] for c in columns))
    whole = segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured)
    assert [s.start_ns for s in out.segments] == [s.start_ns for s in whole.segments]
    for a, b in zip(out.segments, whole.segments):
        np.testing.assert_array_equal(a.position, b.position)
    assert any(note.startswith("put 1 sample(s) logged after later-stamped ones") for note in out.notes)
    assert any(note.startswith("left out 1 sample(s) that repeat the one before") for note in out.notes)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), jitter=st.sampled_from([0.0, 0.05, 0.1]),
       late=st.lists(st.tuples(st.integers(1, 5998), st.integers(1, 4)), min_size=1, max_size=30))
def test_any_late_deliveries_read_as_the_recording_in_order(machine, seed, jitter, late):
    """Messages delivered up to 4 periods late, anywhere (overlapping too), on stamps that jitter."""
    from pgnn_ffw_ros.core.data import segment_recording

    x, loop = machine
    n = min(x.size, 6000)
    rng = np.random.default_rng(seed)
    stamps = T0 + np.arange(n, dtype=np.int64) * 1_000_000 + np.rint(
        rng.uniform(-jitter, jitter, n) * 1e6).astype(np.int64)
    order = np.arange(n)
    for k, by in late:
        order[k:k + by + 1] = np.roll(order[k:k + by + 1], -1)
    # overlapping ones can delay a message by more: past max_gap (5) periods a step back is a clock's, a break
    assume(np.diff(stamps[order]).min() > -4.5e6)
    columns = [c[:n] for c in (loop.y_measured, loop.effort_measured, loop.v_measured)]
    whole = segment_recording(stamps, *columns)
    out = segment_recording(stamps[order], *(c[order] for c in columns))
    assert out.sample_rate == whole.sample_rate
    assert [s.start_ns for s in out.segments] == [s.start_ns for s in whole.segments]
    for a, b in zip(out.segments, whole.segments):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.effort, b.effort)
    steps_back = int(np.count_nonzero(np.diff(stamps[order]) < 0))
    assert any(note.startswith(f"put {steps_back} sample(s) logged after later-stamped ones") for note in out.notes) \
        == bool(steps_back)
    assert out.notes[1 if steps_back else 0:] == whole.notes


@pytest.mark.parametrize("back", [2.5, 0.6, 4.9])
def test_a_clock_set_back_by_a_few_periods_is_refused(machine, back):
    """In stamp order its two sides interleave, a fraction of a period apart: which sample came when is unknown."""
    from pgnn_ffw_ros.core.data import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    stamps[2000:] -= int(back * 1_000_000) + 1_000_000  # sample 2000 is stamped `back` periods before 1999
    with pytest.raises(DatasetError, match=r"the stamps go backwards at t = .* \(sample 2000, after .*\), and in "
                                           r"stamp order two samples lie 0\.\d\d periods apart .*a clock set "
                                           r"back by less than max_gap periods"):
        segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured)


def test_a_stamp_repeated_out_of_order_and_columns_of_another_length_are_refused(machine):
    from pgnn_ffw_ros.core.data import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    stamps[500] = stamps[498]
    with pytest.raises(DatasetError, match=r"samples 498 and 500 share the stamp .* but not their values"):
        segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured)
    with pytest.raises(DatasetError, match=r"the stamps go backwards at t = .* \(sample 1\b.*and never forward"):
        segment_recording(stamps[::-1000].copy(), loop.y_measured[::-1000], loop.effort_measured[::-1000])
    with pytest.raises(DatasetError, match=f"{x.size - 1} effort sample\\(s\\) for {x.size} stamps"):
        segment_recording(stamps, loop.y_measured, loop.effort_measured[1:])


def _moving(position, values=None):
    """``values`` (default ``position``) from the first to the last change of ``position``: a move, no rests."""
    changes = np.flatnonzero(np.diff(position))
    return (position if values is None else values)[changes[0]:changes[-1] + 2]


def test_a_clock_set_back_while_recording_splits_the_recording_and_loses_no_move(machine):
    """A simulation restarted, or a clock stepped back, between two moves: each side is a stretch of its own."""
    from pgnn_ffw_ros.core.data import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    whole = segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured)
    # Half-way through the rest after the second move's start: the rest is cut, not a move.
    rests = [s.start_ns for s in whole.segments]
    k = int((rests[2] - T0) // 1_000_000) - 200
    for back_s in (30.0, 11.0e-3):  # back by far more than max_gap (10) periods, and by 11 periods
        stepped = stamps.copy()
        stepped[k:] -= int(back_s * 1e9) + 1_000_000  # sample k is stamped back_s before sample k - 1
        seg = segment_recording(stepped, loop.y_measured, loop.effort_measured, loop.v_measured)
        assert seg.sample_rate == whole.sample_rate and len(seg.segments) == len(whole.segments)
        for a, b in zip(seg.segments, whole.segments):  # every move whole; only the cut rest differs
            np.testing.assert_array_equal(_moving(a.position), _moving(b.position))
            np.testing.assert_array_equal(_moving(a.position, a.effort), _moving(b.position, b.effort))
        (note,) = [n for n in seg.notes if "step(s) back" in n]
        assert note == (f"split at 1 step(s) back of the stamps, by more than max_gap periods (a clock set back, or a "
                        f"simulation restarted): the first by {back_s:.6g} s, at sample {k}; each side is a stretch "
                        "of its own")


def test_a_simulation_restarted_while_recording_gives_moves_of_their_own_ids(tmp_path, machine):
    """Its clock starts again where it started: a later move starts at an earlier one's time, not its id."""
    x, loop = machine
    n = x.size
    stamps = T0 + np.concatenate([np.arange(n), np.arange(n)]).astype(np.int64) * 1_000_000
    logged = T0 + np.arange(2 * n, dtype=np.int64) * 1_000_000  # the recorder's clock goes on
    twice = [np.concatenate([c, c])[:, None] for c in (loop.y_measured, loop.v_measured, loop.effort_measured)]
    write_recording_bag(tmp_path / "restarted", stamps, ["joint"], *twice, bag_times_ns=logged)
    ds, once = read_dataset(tmp_path / "restarted"), read_dataset(_bag(tmp_path, machine))
    ids = [tr.trajectory_id for tr in ds.trajectories]
    assert ids == [tr.trajectory_id for tr in once.trajectories] + [f"{i}#2" for i in ids[:len(once)]]
    for a, b in zip(ds.trajectories, once.trajectories + once.trajectories):
        np.testing.assert_array_equal(a.r, b.r)


def test_missing_samples_inside_a_move_are_filled_not_split(tmp_path, machine):
    x, loop = machine
    moving = np.flatnonzero(np.abs(loop.v_measured) > 0.5 * np.abs(loop.v_measured).max())
    drop = np.concatenate([[moving[100]], moving[len(moving) // 2] + np.arange(4)])  # 1, and 4 = max_gap - 1
    ds = read_dataset(_dropped(tmp_path, machine, drop, "dropped"))
    alone = read_dataset(_bag(tmp_path, machine))
    assert len(ds) == len(alone) == 3
    assert sum(len(tr) for tr in ds.trajectories) == sum(len(tr) for tr in alone.trajectories)
    assert any("filled 5 missing or non-finite sample(s) in 2 hole(s)" in n for n in ds.preprocessing["notes"])
    r = np.concatenate([tr.r for tr in ds.trajectories])
    r_true = np.concatenate([tr.r for tr in alone.trajectories])
    f = np.concatenate([tr.f for tr in ds.trajectories])
    f_true = np.concatenate([tr.f for tr in alone.trajectories])
    filled = np.flatnonzero(np.abs(r - r_true) + np.abs(f - f_true) > 0)
    assert 0 < filled.size <= 5
    np.testing.assert_allclose(r[filled], r_true[filled], rtol=0, atol=5e-6)  # a 1 µm encoder
    assert np.max(np.abs(f[filled] - f_true[filled])) <= 0.05 * np.ptp(f_true)


def test_a_longer_hole_splits_and_the_next_trajectory_starts_at_rest(tmp_path, machine):
    x, loop = machine
    moving = np.flatnonzero(np.abs(loop.v_measured) > 0.5 * np.abs(loop.v_measured).max())
    hole = moving[len(moving) // 2] + np.arange(10)
    ds = read_dataset(_dropped(tmp_path, machine, hole, "split"))
    notes = ds.preprocessing["notes"]
    assert any("where the axis was moving: a trajectory starts at rest" in n for n in notes), notes
    for tr in ds.trajectories:  # still where each starts
        assert np.max(np.abs(np.diff(tr.r[:6]))) * FS < 0.01


def test_a_recording_that_starts_moving_starts_its_first_trajectory_where_the_axis_is_still(tmp_path, machine):
    x, loop = machine
    first_move = int(np.flatnonzero(np.abs(loop.v_measured) > 0.5 * np.abs(loop.v_measured).max())[0])
    ds = read_dataset(_dropped(tmp_path, machine, np.arange(first_move), "late"))
    assert ds.trajectories[0].t[0] > (first_move + 5) / FS
    for tr in ds.trajectories:  # still where each starts (|v| ≤ 10 mm/s; it moves at ~0.6 m/s), as eq. 3 assumes
        assert np.max(np.abs(np.diff(tr.r[:6]))) * FS < 0.01
    assert any("where the axis was moving" in n for n in ds.preprocessing["notes"])


@pytest.mark.parametrize("fs", [100.0, 200.0, 500.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 8000.0, 10000.0])
def test_rests_are_found_at_any_rate_and_resolution_and_every_trajectory_starts_still(fs):
    """Four moves, 0.7 s of rest between them: four trajectories, each starting where the axis is still.

    Encoders of 10 µm to 10 nm or none, with the recording's velocity or the reader's ``f_s · Δposition``.
    What broke the rest detector (36 of these 100 cases): at 4 kHz, ``f_s · Δposition`` carries round-off
    above 1e-12 of the peak velocity, which passed for the encoder's quantum; at 5 kHz a 10 µm encoder's
    velocity steps in 0.05 m/s, so the slow phases of a move passed for rests and trajectories started
    moving; without any noise, the velocity's "noise" was its own increments, a quarter as large at 4 kHz.
    """
    from pgnn_ffw_ros.core.data.recording import segment_recording

    x = excitation(ExcitationOptions(moves=4, seed=5, rest=0.5, dwell=0.1), fs)
    stamps = T0 + np.rint(np.arange(x.size) * 1e9 / fs).astype(np.int64)
    wrong = []
    for encoder in (1e-5, 1e-6, 1e-7, 1e-8, None):
        loop = simulate_loop(StribeckPlant(), x, discrete_derivatives(x, fs, 1)[1], np.zeros_like(x), fs,
                             gains=pd_gains(5.0, 5.0), measurement=MeasurementModel(encoder_resolution=encoder))
        for source, velocity in (("measured", loop.v_measured), ("f_s·Δposition", None)):
            segments = segment_recording(stamps, loop.y_measured, loop.effort_measured, velocity).segments
            starts = [int(round((seg.start_ns - T0) * fs * 1e-9)) for seg in segments]
            fastest = float(np.max(np.abs(loop.v[starts])))  # the true velocity [m/s]; moves reach 0.3-1 m/s
            if len(segments) != 4 or fastest >= 1e-3:
                wrong.append(f"encoder {encoder}, {source} velocity: {len(segments)} trajectories, the fastest "
                             f"start at {fastest:.2g} m/s")
    assert not wrong, wrong


def test_the_short_moves_of_a_slow_loop_are_kept_and_train_low_passed_and_decimated(tmp_path):
    """A 100 Hz loop's moves of 0.4 s between rests of 0.6 s: four trajectories of about 100 samples each.

    The default keeps every segment that the zero-phase filters take; a count of 200 (the old default) refused
    this recording whole.
    """
    from pgnn_ffw_ros.core.data.preprocessing import SHORTEST_FILTERABLE
    from pgnn_ffw_ros.core.references import point_to_point
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    fs, position, parts = 100.0, 0.0, [np.zeros(60)]
    for d in (0.1, -0.15, 0.08, -0.03):
        move = point_to_point(d, 0.5, 3.0, 60.0, 2000.0, fs, start_position=position, rest_after=0.6)
        parts.append(move[1:])
        position = move[-1]
    x = np.concatenate(parts)
    loop = simulate_loop(StribeckPlant(), x, discrete_derivatives(x, fs, 1)[1], np.zeros_like(x), fs,
                         gains=pd_gains(5.0, 5.0), measurement=MeasurementModel(encoder_resolution=1e-6))
    bag = tmp_path / "slow"
    write_recording_bag(bag, T0 + np.arange(x.size, dtype=np.int64) * 10_000_000, ["joint"],
                        loop.y_measured[:, None], loop.v_measured[:, None], loop.effort_measured[:, None])
    assert DatasetOptions().min_samples == SHORTEST_FILTERABLE
    ds = read_dataset(bag)
    assert len(ds) == 4 and all(60 <= len(tr) < 200 for tr in ds.trajectories), [len(tr) for tr in ds.trajectories]
    with pytest.raises(DatasetError, match="no segment long enough: 4 segment"):
        read_dataset(bag, options=DatasetOptions(min_samples=200))
    for options in (TrainingOptions(cost="model", lowpass_hz=10.0), TrainingOptions(cost="model", decimate=2)):
        theta = train(ds, options=options).theta_by_name
        assert theta["d2r"] == pytest.approx(5.0, rel=0.02), (options, theta)  # the paper plant's mass


def test_the_shortest_filterable_trajectory_is_filtered_and_one_sample_fewer_is_refused_when_decimated():
    from pgnn_ffw_ros.core.data import Dataset, Trajectory, preprocess
    from pgnn_ffw_ros.core.data.preprocessing import SHORTEST_FILTERABLE

    for n, ok in ((SHORTEST_FILTERABLE, True), (SHORTEST_FILTERABLE - 1, False)):
        r = np.zeros(n)  # at rest: nothing is trimmed at the end
        ds = Dataset([Trajectory("a", np.arange(n) / 100.0, r, r)], 100.0)
        for kwargs in ({"lowpass_hz": 10.0}, {"decimate": 2}, {"lowpass_hz": 10.0, "decimate": 2}):
            if ok:
                assert len(preprocess(ds, **kwargs).trajectories[0]) in (n, (n + 1) // 2), kwargs
            elif "decimate" in kwargs:
                with pytest.raises(DatasetError, match="'a': too short to filter"):
                    preprocess(ds, **kwargs)
            else:  # the low-pass alone takes fewer
                assert len(preprocess(ds, **kwargs).trajectories[0]) == n
    with pytest.raises(DatasetError, match="needs at least 16 samples, got 15"):
        preprocess(Dataset([Trajectory("a", np.arange(15) / 100.0, np.zeros(15), np.zeros(15))], 100.0),
                   lowpass_hz=10.0)


def test_a_constant_load_at_rest_splits_and_a_push_against_a_stop_does_not():
    """Still for 1 s twice: once holding 3 N (gravity, say), once pushing 0 → 50 N against a stop."""
    from pgnn_ffw_ros.core.data.recording import segment_recording

    fs = 1000.0

    def move(a, b):  # 1 s from a to b, from rest to rest
        s = np.arange(1000) / 1000.0
        return a + (b - a) * 0.5 * (1 - np.cos(np.pi * s))

    hold = np.ones(1000)
    position = np.concatenate([np.zeros(300), move(0, 0.5), 0.5 * hold, move(0.5, 0), 0 * hold, move(0, 0.5),
                               0.5 * np.ones(300)])
    acceleration = discrete_derivatives(position, fs, 2)[2]
    effort = 5.0 * acceleration
    effort[1300:2300] = np.linspace(0.0, 50.0, 1000)  # the push
    effort[3300:4300] = 3.0                           # the load
    stamps = T0 + np.arange(position.size, dtype=np.int64) * 1_000_000
    segments = segment_recording(stamps, position, effort).segments
    assert len(segments) == 2
    split = (segments[1].start_ns - T0) * 1e-6  # [ms]
    assert 3300 < split < 4300  # inside the load's rest, not the push's


def test_a_velocity_that_is_one_value_throughout_is_not_used_to_find_rests(machine):
    """A driver without a velocity interface publishing 0.0: the rests come from the position instead."""
    from pgnn_ffw_ros.core.data.recording import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    derived = segment_recording(stamps, loop.y_measured, loop.effort_measured)
    zero = segment_recording(stamps, loop.y_measured, loop.effort_measured, np.zeros_like(x))
    assert [s.start_ns for s in zero.segments] == [s.start_ns for s in derived.segments] and len(zero.segments) == 3
    assert any("recorded velocity is 0.0 at every sample" in n for n in zero.notes)


def test_one_glitch_in_the_velocity_does_not_hide_the_rests(machine):
    """A single bad velocity sample (1000 m/s) must not set the scale against which the axis is still."""
    from pgnn_ffw_ros.core.data.recording import segment_recording

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    velocity = loop.v_measured.copy()
    velocity[3000] = 1000.0
    clean = segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured).segments
    glitched = segment_recording(stamps, loop.y_measured, loop.effort_measured, velocity).segments
    assert len(clean) == len(glitched) == 3
    assert [s.start_ns for s in glitched] == [s.start_ns for s in clean]


def test_a_recording_that_never_rests_starts_at_its_first_reversal(tmp_path):
    """The EMPS record as a JointState recording: a continuous excitation, moving at its first sample.

    It used to be dropped whole ("the axis never rests"). From its first reversal, where the velocity
    passes through zero, its model-only θ lies within 2% of the CSV record's (measured: 1.2%, 1.9%,
    −1.4% and 0.1%).
    """
    from pgnn_ffw_ros.core.data.recording import segment_recording
    from pgnn_ffw_ros.core.training import TrainingOptions, train
    from pgnn_ffw_ros.emps import EMPS_BASIS, EMPS_LOWPASS_HZ, emps_dataset

    record = emps_dataset()
    tr, fs = record.trajectories[0], record.sample_rate
    stamps = T0 + np.rint(np.arange(tr.r.size) * 1e9 / fs).astype(np.int64)
    write_recording_bag(tmp_path / "emps", stamps, ["axis"], tr.r[:, None], None, tr.f[:, None])
    ds = read_dataset(tmp_path / "emps")
    assert len(ds) == 1 and any("starts at the first reversal" in n for n in ds.preprocessing["notes"])
    start = int(round(ds.trajectories[0].t[0] * fs))
    v = np.diff(tr.r) * fs
    assert np.signbit(v[start - 2]) != np.signbit(v[start])  # the velocity changes sign within a sample of it
    options = TrainingOptions(cost="model", basis=EMPS_BASIS, lowpass_hz=EMPS_LOWPASS_HZ)
    np.testing.assert_allclose(train(ds, options=options).theta, train(record, options=options).theta, rtol=0.02)
    # never resting, never reversing: nothing can start at rest
    t = np.arange(3000) / 1000.0
    with pytest.raises(DatasetError, match="never rests or reverses"):
        segment_recording(T0 + np.arange(3000, dtype=np.int64) * 1_000_000, 0.1 * t, np.ones_like(t))


def test_multi_joint_recordings_need_a_joint(tmp_path, machine):
    bag = _bag(tmp_path, machine, names=("a", "b"))
    with pytest.raises(DatasetError, match=r"name 2 joints \['a', 'b'\]; choose one with --joint"):
        read_dataset(bag)
    assert read_dataset(bag, options=DatasetOptions(joint="b")).preprocessing["joint"] == "b"
    with pytest.raises(DatasetError, match=r"no message on 'joint_states' names joint 'c'; its \d+ messages name "
                                           r"\[\['a', 'b'\]\]"):
        read_dataset(bag, options=DatasetOptions(joint="c"))


def _shared_topic_bag(path, machine, *, arm="joint", gripper="gripper"):
    """The arm's 1 kHz JointState and a gripper driver's own at 10 Hz, both on joint_states."""
    x, loop = machine
    ts = _typestore()
    T = ts.types
    Time, Header, Msg = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[JOINT_STATE]

    def write(bag, stamp, name, p, v, e):
        header = Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id="")
        msg = Msg(header=header, name=[name], position=np.array([p]), velocity=np.array([v]), effort=np.array([e]))
        bag.write("joint_states", stamp, ts.serialize_cdr(msg, JOINT_STATE))

    gripper_messages = 0
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(x.size):
            stamp = T0 + k * 1_000_000
            write(bag, stamp, arm, loop.y_measured[k], loop.v_measured[k], loop.effort_measured[k])
            if k % 100 == 50:
                write(bag, stamp + 300_000, gripper, 0.01, 0.0, 5.0)
                gripper_messages += 1
    return path, gripper_messages


@pytest.mark.parametrize("left_out", ["empty", "misshapen"])
def test_messages_without_the_joint_s_effort_or_position_are_missing_samples(tmp_path, machine, left_out):
    """A driver that leaves a field out now and then: holes filled as a sensor's NaN is, counted, not a refusal.

    A field with another number of values than names (JointState allows none or one per name) is as good as
    left out: which value is whose is not known.
    """
    x, loop = machine
    ts = _typestore()
    T = ts.types
    Time, Header, Msg = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[JOINT_STATE]
    lacking = {"effort": set(range(700, x.size, 503)), "position": set(range(900, x.size, 701))}
    with BagWriter(tmp_path / "lacking") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(x.size):
            stamp = T0 + k * 1_000_000
            missing = [] if left_out == "empty" else [0.5, 0.5]  # two values for one name
            fields = {f: np.array(missing if k in lacking[f] else [v]) for f, v in
                      (("position", loop.y_measured[k]), ("effort", loop.effort_measured[k]))}
            msg = Msg(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                      name=["joint"], velocity=np.array([loop.v_measured[k]]), **fields)
            bag.write("joint_states", stamp, ts.serialize_cdr(msg, JOINT_STATE))
    ds, whole = read_dataset(tmp_path / "lacking"), read_dataset(_bag(tmp_path, machine))
    notes = ds.preprocessing["notes"]
    for f in ("effort", "position"):
        assert any(f"{len(lacking[f])} message(s) carry no {f} for joint 'joint'" in n for n in notes), notes
    assert any("filled" in n for n in notes)
    assert len(ds) == len(whole)
    for a, b in zip(ds.trajectories, whole.trajectories):  # the fills are close to what was not logged
        assert a.trajectory_id == b.trajectory_id and np.max(np.abs(a.r - b.r)) < 1e-5


def test_a_field_that_never_has_one_value_per_name_is_refused_saying_so(tmp_path):
    ts = _typestore()
    T = ts.types
    Time, Header, Msg = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T[JOINT_STATE]
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(500):
            stamp = T0 + k * 1_000_000
            msg = Msg(header=Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                      name=["other", "joint"], position=np.array([float(k)]), velocity=np.zeros(2),
                      effort=np.zeros(2))
            bag.write("joint_states", stamp, ts.serialize_cdr(msg, JOINT_STATE))
    with pytest.raises(DatasetError, match=r"message 0 .*: no message gives joint 'joint' a usable position: the "
                                           r"first holds 1 value\(s\) for 2 names, and JointState needs one per name "
                                           r"\(or none\)$"):
        read_dataset(tmp_path / "bag", options=DatasetOptions(joint="joint"))


def test_another_publishers_messages_on_the_topic_are_left_out_for_the_joint_counted(tmp_path, machine):
    bag, gripper_messages = _shared_topic_bag(tmp_path / "shared", machine)
    ds = read_dataset(bag, options=DatasetOptions(joint="joint"))
    alone = read_dataset(_bag(tmp_path, machine))
    assert len(ds) == len(alone) == 3 and ds.preprocessing["messages_left_out"] == gripper_messages
    for a, b in zip(ds.trajectories, alone.trajectories):
        np.testing.assert_array_equal(a.r, b.r)
        np.testing.assert_array_equal(a.f, b.f)
    assert any(f"left out {gripper_messages} message(s)" in note and "['gripper']" in note
               for note in ds.preprocessing["notes"])


def test_single_joint_messages_of_two_joints_are_not_mixed_into_one_signal(tmp_path, machine):
    bag, _ = _shared_topic_bag(tmp_path / "shared", machine)
    with pytest.raises(DatasetError, match=r"message 51 .* names joint 'gripper', but message 0 names 'joint'; "
                                           r"choose one with --joint"):
        read_dataset(bag)


@pytest.mark.parametrize("case,needle", [
    ("no effort", "joint 'joint' has no effort, nor in any message after it; .* exports an effort state interface"),
    ("repeat", r"samples 498 and 499 share the stamp t = .* but not their values"),
    ("off grid", r"intervals lie more than 25% of a period off the uniform grid .* the stamps are not a sampled "
                 r"signal .* --grid-tolerance"),
    ("too short", "no segment long enough"),
])
def test_bad_recordings_are_refused_naming_the_place(tmp_path, machine, case, needle):
    x, _ = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    if case == "repeat":  # the bag orders it next to its twin
        stamps[500] = stamps[498]
    if case == "off grid":  # stamped whenever: intervals of 0.5 to 1.5 periods
        stamps = T0 + np.cumsum(np.random.default_rng(1).integers(500_000, 1_500_000, x.size))
    options = DatasetOptions(min_samples=10**8) if case == "too short" else None
    bag = _bag(tmp_path, machine, stamps=stamps, effort=case != "no effort")
    with pytest.raises(DatasetError, match=needle):
        read_dataset(bag, options=options)


def test_a_bag_without_the_topic_says_what_it_holds(tmp_path, machine):
    bag = _bag(tmp_path, machine, topic="other_states")
    with pytest.raises(DatasetError, match=r"neither a JointState recording on 'joint_states' nor JointTrajectory pairs"
                                           r".*other_states \(sensor_msgs/msg/JointState\)"):
        read_dataset(bag)
    assert len(read_dataset(bag, options=DatasetOptions(topic="other_states"))) == 3


def test_another_message_type_on_the_topic_is_refused(tmp_path):
    ts = _typestore()
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("joint_states", TRAJECTORY)
        bag.write("joint_states", 1, ts.serialize_cdr(ts.types[TRAJECTORY](
            header=ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                   frame_id=""), joint_names=[], points=[]), TRAJECTORY))
    with pytest.raises(DatasetError, match="topic 'joint_states' has type trajectory_msgs/msg/JointTrajectory"):
        read_dataset(tmp_path / "bag")


def test_a_corrupt_payload_is_a_dataset_error(tmp_path):
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        bag.write("joint_states", 1, b"\x00\x01\x00\x00garbage")
        bag.write("joint_states", 2, b"")
    with pytest.raises(DatasetError, match="message 0 .* cannot decode the sensor_msgs/msg/JointState message"):
        read_dataset(tmp_path / "bag")


def test_messages_that_do_not_decode_among_good_ones_are_missing_samples_warned_of(tmp_path, machine):
    """A bag without checksums (sqlite3, or an MCAP file written without them) can hold a message damaged on
    disk. It is left out and warned of, naming the first, and its sample is missing, as a lost message's
    is; the recording is not refused for it. When no message decodes, the first one's error is the refusal."""
    from rosbags.rosbag2 import Reader

    clean = _bag(tmp_path, machine)
    with Reader(clean) as reader:
        raws = [(t, bytes(raw)) for _, t, raw in reader.messages()]
    damaged = {500: raws[500][1][:37], 501: b"", 1500: raws[1500][1][:-9]}
    with BagWriter(tmp_path / "damaged") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k, (t, raw) in enumerate(raws):
            bag.write("joint_states", t, damaged.get(k, raw))
    ds, reference = read_dataset(tmp_path / "damaged"), read_dataset(clean)
    warning = ds.preprocessing["warnings"][0]
    assert re.fullmatch(r"left out 3 message\(s\) on 'joint_states' that do not decode \(the first: .*damaged: "
                        r"topic 'joint_states', message 500 \(bag time .*\): cannot decode the sensor_msgs/msg/"
                        r"JointState message \(\w+\)\): the bag is damaged, and the samples they held are missing",
                        warning)
    assert "warnings" not in reference.preprocessing
    # the holes of one and two samples are filled, and the moves are those of the undamaged recording
    assert [tr.r.size for tr in ds.trajectories] == [tr.r.size for tr in reference.trajectories]
    for tr, ref in zip(ds.trajectories, reference.trajectories):
        np.testing.assert_allclose(tr.r, ref.r, rtol=0, atol=1e-5)
    with BagWriter(tmp_path / "none") as bag:
        bag.add_topic("joint_states", JOINT_STATE)
        for k in range(3):
            bag.write("joint_states", k + 1, raws[k][1][:20])
    with pytest.raises(DatasetError, match="message 0 .* cannot decode the sensor_msgs/msg/JointState message"):
        read_dataset(tmp_path / "none")


def test_a_bag_its_recorder_never_closed_is_refused_with_that_reason(tmp_path, machine):
    bag = _bag(tmp_path, machine)
    (bag / "metadata.yaml").unlink()  # what SIGKILL leaves: the data, not the metadata
    with pytest.raises(DatasetError, match="no metadata.yaml.*killed before closing the bag"):
        read_dataset(bag)


def test_the_pairs_layout_still_reads_and_only_its_topics(tmp_path, small_dataset):
    write_dataset(small_dataset, tmp_path / "pairs", format="mcap")
    ds = read_dataset(tmp_path / "pairs")
    assert ds.preprocessing["layout"] == "pairs" and len(ds) == 3
    shutil.rmtree(tmp_path / "pairs")


def test_a_machines_recording_trains_a_filter(tmp_path, machine):
    """r := measured position, f := applied effort (Definition 1): the model recovers the plant's mass."""
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    model = train(read_dataset(_bag(tmp_path, machine)), options=TrainingOptions(cost="model", lowpass_hz=50.0))
    assert model.theta_by_name["d2r"] == pytest.approx(5.0, rel=0.02)


def test_by_default_a_quantised_recording_is_low_passed_and_the_mass_is_not_shrunk(tmp_path, machine, capsys):
    """A 1 µm encoder at 1 kHz: d2r is mostly quantisation noise, and unfiltered least squares halves the mass."""
    from pgnn_ffw_ros.cli import main
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    ds = read_dataset(_bag(tmp_path, machine))
    default = train(ds, options=TrainingOptions(cost="model"))
    auto = default.metadata["dataset"]["preprocessing"]["lowpass_auto"]
    assert auto["quantum"] == pytest.approx(1e-6, rel=1e-6) and auto["share"] > 0.5 and auto["suggested_lowpass_hz"]
    assert default.metadata["dataset"]["preprocessing"]["lowpass_hz"] == auto["suggested_lowpass_hz"]
    assert default.theta_by_name["d2r"] == pytest.approx(5.0, rel=0.01) and "warnings" not in default.metadata
    off = train(ds, options=TrainingOptions(cost="model", lowpass_hz=None))
    assert off.theta_by_name["d2r"] < 0.6 * 5.0
    assert "about" in off.metadata["warnings"][0] and "lowpass_hz" in off.metadata["warnings"][0]
    assert main(["train", "--dataset", str(tmp_path / "bag"), "--out", str(tmp_path / "m"), "--cost", "model",
                 "--lowpass-hz", "0"]) == 0
    err = capsys.readouterr().err
    assert "pgnn-ffw: warning: d2r of the training data is about" in err and "quantised signal of step 1e-06" in err
    assert main(["train", "--dataset", str(tmp_path / "bag"), "--out", str(tmp_path / "m"), "--cost", "model"]) == 0
    err = capsys.readouterr().err
    assert "pgnn-ffw: lowpass auto: d2r of r was about" in err and "warning" not in err


def test_a_noisy_sensor_at_a_high_rate_is_low_passed_enough_and_too_little_filtering_is_warned_of(tmp_path):
    """1 µm of white noise at 4 kHz makes d2r's noise 1000 times its signal: ``auto`` must cut deep enough.

    Measured: one estimate from the raw data cut off at 300 Hz and gave a mass of 3.04 for 5, without a
    warning, because the filtered data's own fourth difference no longer sees white noise.
    """
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    fs = 4000.0
    x = excitation(ExcitationOptions(moves=4, seed=5, rest=0.5, dwell=0.1), fs)
    loop = simulate_loop(StribeckPlant(), x, discrete_derivatives(x, fs, 1)[1], np.zeros_like(x), fs,
                         gains=pd_gains(5.0, 5.0), measurement=MeasurementModel(position_noise_std=1e-6))
    stamps = T0 + np.rint(np.arange(x.size) * 1e9 / fs).astype(np.int64)
    write_recording_bag(tmp_path / "bag", stamps, ["joint"], loop.y_measured[:, None], loop.v_measured[:, None],
                        loop.effort_measured[:, None])
    ds = read_dataset(tmp_path / "bag")
    default = train(ds, options=TrainingOptions(cost="model"))
    assert default.theta_by_name["d2r"] == pytest.approx(5.0, rel=0.01) and "warnings" not in default.metadata
    shallow = train(ds, options=TrainingOptions(cost="model", lowpass_hz=300.0))
    assert shallow.theta_by_name["d2r"] < 0.9 * 5.0
    warning = shallow.metadata["warnings"][0]
    assert "d2r of the training data is about" in warning
    assert f"lowpass_hz {default.metadata['dataset']['preprocessing']['lowpass_hz']:g}" in warning


def test_a_model_is_evaluated_on_a_recording_conditioned_as_its_training_data(tmp_path, machine, capsys):
    import json

    from pgnn_ffw_ros.cli import main
    from pgnn_ffw_ros.core.evaluation import evaluate_model, training_conditioning
    from pgnn_ffw_ros.core.training import TrainingOptions, train

    ds = read_dataset(_bag(tmp_path, machine))
    model = train(ds, options=TrainingOptions(cost="model"))
    assert training_conditioning(model) == {"lowpass_hz": model.metadata["dataset"]["preprocessing"]["lowpass_hz"],
                                            "decimate": 1} and training_conditioning(model)["lowpass_hz"]
    conditioned = evaluate_model(model, ds)["overall"]["relative"]
    raw = evaluate_model(model, ds, condition=False)["overall"]["relative"]
    assert conditioned < 0.1 < 0.5 < raw  # measured 0.05 and 0.85: the raw d2r is encoder steps
    from pgnn_ffw_ros.core.model_file import save_model
    save_model(model, tmp_path / "m.safetensors")
    assert main(["evaluate", "--model", str(tmp_path / "m.safetensors"), "--dataset", str(tmp_path / "bag"),
                 "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["overall"]["relative"] == pytest.approx(conditioned, rel=1e-12)
    lowpass = training_conditioning(model)["lowpass_hz"]
    assert f"low-passed at {lowpass:g} Hz, as the model's training data were" in out.err
    halved = train(ds, options=TrainingOptions(cost="model", decimate=2))  # a model at 500 Hz, data at 1 kHz
    assert training_conditioning(halved)["decimate"] == 2 and evaluate_model(halved, ds)["overall"]["relative"] < 0.1


def test_a_sensors_nan_is_a_missing_sample_filled_not_a_refused_recording(tmp_path, machine):
    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    alone = read_dataset(_bag(tmp_path, machine))
    effort = loop.effort_measured.copy()
    effort[3000] = np.nan  # inside the first move
    write_recording_bag(tmp_path / "nan", stamps, ["joint"], loop.y_measured[:, None], loop.v_measured[:, None],
                        effort[:, None])
    ds = read_dataset(tmp_path / "nan")
    assert len(ds) == len(alone)
    assert all(np.isfinite(tr.f).all() and np.isfinite(tr.r).all() for tr in ds.trajectories)
    assert sum(len(tr) for tr in ds.trajectories) == sum(len(tr) for tr in alone.trajectories)
    # Only the effort was not measured: the sample's position is kept as it was.
    np.testing.assert_array_equal(np.concatenate([tr.r for tr in ds.trajectories]),
                                  np.concatenate([tr.r for tr in alone.trajectories]))
    assert any("filled 1 missing or non-finite sample(s) in 1 hole(s) of up to 9 samples (the first at t = 3.000 s)"
               in note for note in ds.preprocessing["notes"])
    write_recording_bag(tmp_path / "all", stamps, ["joint"], loop.y_measured[:, None], loop.v_measured[:, None],
                        np.full((x.size, 1), np.nan))
    with pytest.raises(DatasetError, match=rf"the effort is NaN or inf in every one of its {x.size} messages"):
        read_dataset(tmp_path / "all")


@pytest.mark.parametrize("velocity", [np.full(1000, 5e-324), np.r_[np.zeros(500), np.full(500, 1.7e308)],
                                      np.r_[np.zeros(500), np.full(500, -1.7e308), np.full(500, 1.7e308)]])
def test_still_samples_of_velocities_at_the_ends_of_the_float_range_give_no_arithmetic_error(velocity):
    """Found by mangling a bag's bytes: a denormal peak made the still threshold 0 (ZeroDivisionError), and
    velocities near the largest float made the noise infinite (OverflowError in the window's length)."""
    from pgnn_ffw_ros.core.data.recording import still_samples

    still = still_samples(velocity, 1000.0)
    assert still.dtype == bool and still.shape == velocity.shape


def test_a_sample_cut_off_by_a_gap_is_dropped_without_a_warning(machine):
    """A stretch of one sample has no noise level: its velocity window was 0, and numpy warned of an empty mean."""
    import warnings

    from pgnn_ffw_ros.core.data import segment_recording
    from pgnn_ffw_ros.core.data.recording import still_samples

    x, loop = machine
    stamps = T0 + np.arange(x.size, dtype=np.int64) * 1_000_000
    stamps[1:] += 1_000_000_000  # the recorder paused for a second after its first message
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert still_samples(np.array([0.3]), 1000.0).tolist() == [False]  # moving: its peak, nothing to compare
        whole = segment_recording(stamps, loop.y_measured, loop.effort_measured, loop.v_measured)
    assert any(note.startswith("dropped 0.001 s at t = 0.000 s: the axis never rests") for note in whole.notes)


@pytest.fixture(scope="module")
def recording_files(tmp_path_factory):
    """A small JointState recording in each storage, as bytes per file: two moves between rests."""
    files = {}
    n = 3000
    pos = np.concatenate([np.zeros(500), 0.5 * (1 - np.cos(np.linspace(0, np.pi, 2000))), np.ones(500)])
    eff = np.gradient(np.gradient(pos)) * 1e6 + 0.1 * np.sign(np.gradient(pos))
    for storage in ("mcap", "sqlite3"):
        bag = tmp_path_factory.mktemp(storage) / "bag"
        write_recording_bag(bag, np.arange(n) * 1_000_000 + 1_000_000_000, ["joint"], pos[:, None],
                            np.zeros((n, 1)), eff[:, None], storage=storage)
        read_dataset(bag)
        files[storage] = {p.name: p.read_bytes() for p in bag.iterdir()}
    return files


@pytest.mark.parametrize("layout", ["recording", "pairs"])
@pytest.mark.parametrize("column, value, held", [("data", None, "NoneType for its data"),
                                                 ("data", "text", "str for its data"),
                                                 ("data", 1.5, "float for its data"),
                                                 ("timestamp", None, "bytes for its data and None for its bag time"),
                                                 ("timestamp", "x", "bytes for its data and 'x' for its bag time")])
def test_a_sqlite3_row_without_bytes_or_time_is_a_damaged_bag(tmp_path, recording_files, small_dataset, layout,
                                                              column, value, held):
    """Found by overwriting a byte of the database: a message's data read as NULL escaped as a TypeError."""
    import sqlite3

    bag = tmp_path / "bag"
    if layout == "recording":
        bag.mkdir()
        for name, data in recording_files["sqlite3"].items():
            (bag / name).write_bytes(data)
    else:
        write_dataset(small_dataset, bag, format="sqlite3")
    (db,) = bag.glob("*.db3")
    with sqlite3.connect(db) as con:  # the table without its NOT NULL constraints, as a damaged page reads
        con.executescript("CREATE TABLE loose AS SELECT * FROM messages; DROP TABLE messages; "
                          "ALTER TABLE loose RENAME TO messages;")
        con.execute(f"UPDATE messages SET {column} = ? WHERE id = 5", (value,))
    with pytest.raises(DatasetError, match=rf"the bag is damaged: message \d+ on '\w+' has {held}"):
        read_dataset(bag)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(storage=st.sampled_from(["mcap", "sqlite3"]),
       flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=5),
       metadata_too=st.booleans())
def test_a_recording_with_bytes_overwritten_reads_or_gives_a_dataset_error(tmp_path_factory, recording_files, storage,
                                                                           flips, metadata_too):
    """Any byte of the storage file (and of metadata.yaml) overwritten: a dataset or a PGNNError, nothing else.

    600 such bags per storage once here: one velocity made the still threshold 0 (see the test above).
    """
    from pgnn_ffw_ros.core.errors import PGNNError

    bag = tmp_path_factory.mktemp("mangled") / "bag"
    bag.mkdir()
    for name, data in recording_files[storage].items():
        data = bytearray(data)
        if name != "metadata.yaml" or metadata_too:
            for where, value in flips:
                data[int(where * len(data))] = value
        (bag / name).write_bytes(bytes(data))
    try:
        read_dataset(bag)
    except PGNNError:
        pass
