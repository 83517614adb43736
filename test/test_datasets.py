# Copyright 2026 pgnn_ffw_ros maintainers
# SPDX-License-Identifier: Apache-2.0
"""Dataset files: CSV and rosbag2 round trips, and validation errors that name the place."""

import re

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st
import pytest

from pgnn_ffw_ros.core.data import (Dataset, Trajectory, preprocess, read_csv_dataset, read_dataset,
                                    read_reference_csv, validate_for_basis, write_dataset)
from pgnn_ffw_ros.core.errors import DatasetError


def _same(a: Dataset, b: Dataset):
    assert a.sample_rate == pytest.approx(b.sample_rate, rel=1e-9)
    assert [t.trajectory_id for t in a.trajectories] == [t.trajectory_id for t in b.trajectories]
    for x, y in zip(a.trajectories, b.trajectories):
        np.testing.assert_array_equal(x.r, y.r)
        np.testing.assert_array_equal(x.f, y.f)
        np.testing.assert_allclose(x.t, y.t, atol=1e-9)


def test_csv_round_trip_is_exact(tmp_path, small_dataset):
    write_dataset(small_dataset, tmp_path / "d.csv")
    back = read_dataset(tmp_path / "d.csv")
    _same(small_dataset, back)
    assert back.fingerprint() == small_dataset.fingerprint()


@pytest.mark.parametrize("fmt", ["mcap", "sqlite3"])
def test_bag_round_trip(tmp_path, small_dataset, fmt):
    write_dataset(small_dataset, tmp_path / "bag", format=fmt)
    assert (tmp_path / "bag" / "metadata.yaml").exists()
    back = read_dataset(tmp_path / "bag")
    _same(small_dataset, back)


def _object_pair_message(stamp_ns, frame_id, t, values, field_name, *, little_endian=True):
    """The pairs layout's message as rosbags serializes it from objects, one point object per sample."""
    from pgnn_ffw_ros.core.data.bag_format import TRAJECTORY, _typestore

    ts = _typestore()
    T = ts.types
    empty = np.empty(0)
    points = []
    for ti, vi in zip(t - t[0], values):
        total = int(round(float(ti) * 1e9))
        kw = {"positions": empty, "velocities": empty, "accelerations": empty, "effort": empty,
              field_name: np.array([vi])}
        points.append(T["trajectory_msgs/msg/JointTrajectoryPoint"](
            **kw, time_from_start=T["builtin_interfaces/msg/Duration"](sec=total // 10**9, nanosec=total % 10**9)))
    stamp = T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    header = T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
    msg = T[TRAJECTORY](header=header, joint_names=["joint"], points=points)
    return bytes(ts.serialize_cdr(msg, TRAJECTORY, little_endian=little_endian))


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), fs=st.sampled_from([1.0, 1000.0, 4096.0, 1e6]), t0=st.floats(-5, 5),
       field_name=st.sampled_from(["positions", "effort"]), seed=st.integers(0, 2**32 - 1),
       frame_id=st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12))
def test_a_pairs_message_is_the_bytes_rosbags_serializes_from_point_objects(n, fs, t0, field_name, seed, frame_id):
    from pgnn_ffw_ros.core.data.bag_format import _pair_message

    rng = np.random.default_rng(seed)
    t, values = t0 + np.arange(n) / fs, rng.standard_normal(n) * 10.0 ** rng.integers(-9, 9)
    stamp = int(rng.integers(1, 2**31)) * 1_000_000_000
    ours = _pair_message(stamp, frame_id, t, values, field_name)
    assert ours == _object_pair_message(stamp, frame_id, t, values, field_name)


def test_a_pairs_bag_in_big_endian_cdr_reads_through_rosbags_the_same(tmp_path, small_dataset):
    """Another writer's encoding, which the numpy codec leaves to rosbags: the same dataset."""
    from pgnn_ffw_ros.core.data.bag_format import TRAJECTORY, BagWriter

    with BagWriter(tmp_path / "bag") as bag:
        for topic in ("reference", "input"):
            bag.add_topic(topic, TRAJECTORY)
        for j, tr in enumerate(small_dataset.trajectories):
            stamp = (j + 1) * 1_000_000_000
            for topic, values, field_name in (("reference", tr.r, "positions"), ("input", tr.f, "effort")):
                bag.write(topic, stamp, _object_pair_message(stamp, tr.trajectory_id, tr.t, values, field_name,
                                                             little_endian=False))
    _same(small_dataset, read_dataset(tmp_path / "bag"))


def test_a_pairs_message_of_two_joints_or_ragged_points_is_refused_naming_it(tmp_path):
    from pgnn_ffw_ros.core.data.bag_format import TRAJECTORY, BagWriter
    from pgnn_ffw_ros.core.trajectory_codec import encode_joint_trajectory

    def message(positions):
        n = len(positions)
        empty = np.empty((n, 0))
        return encode_joint_trajectory(stamp_sec=1, stamp_nanosec=0, frame_id="a", joint_names=["j", "k"],
                                       sec=np.zeros(n, dtype=np.int64), nanosec=np.arange(n) * 1_000_000,
                                       positions=positions, velocities=empty, accelerations=empty, effort=empty)

    with BagWriter(tmp_path / "bag") as bag:
        for topic in ("reference", "input"):
            bag.add_topic(topic, TRAJECTORY)
        bag.write("reference", 1, message(np.zeros((5, 2))))
        bag.write("input", 1, message(np.zeros((5, 2))))
    with pytest.raises(DatasetError, match=r"trajectory 'a' .*: point 0 has 2 positions, expected 1 \(one joint\)"):
        read_dataset(tmp_path / "bag")


def test_a_pairs_message_whose_partner_is_missing_is_left_out_warned_of_and_a_bag_of_no_pair_refused(
        tmp_path, small_dataset):
    """What `pgnn-ffw recover` writes of a pairs bag cut between a trajectory's reference and its input: the
    whole trajectories read, the cut one is left out with a warning; it refused the whole bag before."""
    from rosbags.rosbag2 import Reader

    from pgnn_ffw_ros.core.data.bag_format import TRAJECTORY, BagWriter

    write_dataset(small_dataset, tmp_path / "whole", format="mcap")
    with Reader(tmp_path / "whole") as reader:
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    last_input = max(k for k, (topic, _, _) in enumerate(messages) if topic == "input")
    first_reference = min(k for k, (topic, _, _) in enumerate(messages) if topic == "reference")
    for name, dropped in (("cut", {last_input}), ("no reference", {first_reference}),
                          ("no input", {k for k, m in enumerate(messages) if m[0] == "input"})):
        with BagWriter(tmp_path / name) as bag:
            for topic in ("reference", "input"):
                bag.add_topic(topic, TRAJECTORY)
            for k, (topic, t, raw) in enumerate(messages):
                if k not in dropped:
                    bag.write(topic, t, raw)
    n = len(small_dataset.trajectories)
    for name, match in (("cut", r"trajectory '.+' \(stamp \d+ ns\): no message on 'input' with the same "
                                r"header.stamp"),
                        ("no reference", r"the input message with header.stamp \d+ ns: no reference")):
        ds = read_dataset(tmp_path / name)
        assert len(ds.trajectories) == n - 1
        (warning,) = ds.preprocessing["warnings"]
        assert re.fullmatch(rf"left out 1 message\(s\) whose partner is missing \(the first: {match}\): a bag cut "
                            r"short or recovered ends so; the trajectories they held are not in the dataset", warning)
    written = {tr.trajectory_id: tr for tr in small_dataset.trajectories}
    for back in read_dataset(tmp_path / "cut").trajectories:  # the others, as they were written
        np.testing.assert_array_equal(back.r, written[back.trajectory_id].r)
        np.testing.assert_array_equal(back.f, written[back.trajectory_id].f)
    assert "warnings" not in read_dataset(tmp_path / "whole").preprocessing
    with pytest.raises(DatasetError, match="no message on 'input' with the same header.stamp, and no trajectory "
                                           "has both a reference and an input"):
        read_dataset(tmp_path / "no input")


def test_bag_refuses_to_overwrite(tmp_path, small_dataset):
    write_dataset(small_dataset, tmp_path / "bag", format="mcap")
    with pytest.raises(DatasetError, match="exists"):
        write_dataset(small_dataset, tmp_path / "bag", format="mcap")


def _write(tmp_path, text):
    p = tmp_path / "x.csv"
    p.write_text(text)
    return p


HEADER = "trajectory_id,t,r,f\n"


@pytest.mark.parametrize("body,match", [
    ("a,0,0,0\na,0.1,1,1\na,0.1,2,2\n", r"trajectory 'a'.*not increasing at row 4"),
    ("a,0,0,0\na,0.1,1,1\na,0.3,2,2\na,0.4,2,2\n",
     r"trajectory 'a'.*not uniform at row 4 .*\); a CSV dataset holds samples on one grid.*rosbag2 JointState"),
    ("a,0,0,0\na,0.1,nan,1\na,0.2,2,2\n", r"trajectory 'a': r: row 3 is nan"),
    ("a,0,0,0\na,0.1,1,inf\na,0.2,2,2\n", r"f: row 3 is inf"),
    ("a,0,0,0\na,0.1,x,1\n", r"row 3, column r: 'x' is not a number"),
    ("a,0,0,0\na,0.1,1\n", r"row 3 has 3 fields"),
    ("a,0,0,0\na,0.1,1,1\nb,0,0,0\nb,0.2,1,1\n", r"trajectory 'b' is sampled at 5 Hz but trajectory 'a' at 10 Hz"),
    ("a,0,0,0\n", r"needs at least 2 samples"),
    ("", r"holds no trajectories"),
])
def test_csv_validation_names_trajectory_and_row(tmp_path, body, match):
    with pytest.raises(DatasetError, match=match):
        read_dataset(_write(tmp_path, HEADER + body))


def test_missing_column_and_file(tmp_path):
    with pytest.raises(DatasetError, match=r"missing column\(s\) \['f'\]"):
        read_dataset(_write(tmp_path, "trajectory_id,t,r\na,0,0\n"))
    with pytest.raises(DatasetError, match=r"the header is \['t;r;f'\] \(separated by ';'\? the columns must be "
                                           r"separated by commas\)$"):  # a spreadsheet's export in some locales
        read_dataset(_write(tmp_path, "t;r;f\n0;0,5;1\n"))
    with pytest.raises(DatasetError, match=r"missing column\(s\) \['f'\]; the header is \['t', 'r'\] \(name the "
                                           r"file's own columns with the dataset option columns, ROLE=COLUMN, "
                                           r"e\.g\. r=position,f=force\)$"):
        read_dataset(_write(tmp_path, "t,r\n0,1\n"))
    with pytest.raises(DatasetError, match=r"missing column\(s\) \['r'\]; the header is \['t', 'x'\]$"):
        read_reference_csv(_write(tmp_path, "t,x\n0,1\n"))  # no columns option where references are read
    with pytest.raises(DatasetError, match="nope.csv: no such file or directory$"):
        read_dataset(tmp_path / "nope.csv")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    (tmp_path / "dangling").symlink_to(tmp_path / "gone.csv")
    for link in ("loop", "dangling"):
        with pytest.raises(DatasetError, match=f"{link}: a symbolic link to no file \\(its target is missing, or the "
                                               "links loop\\)$"):
            read_dataset(tmp_path / link)


def test_two_trajectories_written_without_ids_are_refused_with_the_id_column_named(tmp_path):
    """Without the id column a second trajectory reads as time jumping back: the refusal says what is missing."""
    two = "0,0,0\n0.1,1,1\n0.2,2,2\n0,0,0\n0.1,1,1\n0.2,2,2\n"
    with pytest.raises(DatasetError, match=r"not increasing at row 5 .*the file has no trajectory_id column, so it "
                                           r"reads as one trajectory: give each trajectory its own trajectory_id$"):
        read_dataset(_write(tmp_path, "t,r,f\n" + two))
    with pytest.raises(DatasetError, match=r"has no run column.*its own run$"):  # the name --columns gives it
        read_csv_dataset(_write(tmp_path, "t,r,f\n" + two), columns="trajectory_id=run")
    for waypoints in (None, 10.0):  # refused by the grid check, and as waypoints
        with pytest.raises(DatasetError, match=r"has no trajectory_id column"):
            read_reference_csv(_write(tmp_path, "t,r\n" + "".join(line.rsplit(",", 1)[0] + "\n"
                                                                  for line in two.splitlines())),
                               sample_rate=waypoints)
    with pytest.raises(DatasetError) as repeated:  # a waypoint time given twice: no second trajectory to suspect
        read_reference_csv(_write(tmp_path, "t,r\n0,0\n0.5,1\n0.5,2\n1,3\n"), sample_rate=10.0)
    assert str(repeated.value).endswith("waypoint times do not increase at waypoint 2 (t = 0.5 after 0.5)")
    with pytest.raises(DatasetError) as with_ids:  # the ids are there: the hint would be wrong
        read_dataset(_write(tmp_path, HEADER + "".join(f"a,{line}\n" for line in two.splitlines())))
    assert "not increasing" in str(with_ids.value) and "trajectory_id column" not in str(with_ids.value)


def test_rank_and_length_checks_name_the_trajectory():
    fs = 10.0
    ok = np.sin(np.arange(30) / 3.0)
    ds = Dataset([Trajectory("good", np.arange(30) / fs, ok, ok),
                  Trajectory("flat", np.arange(30) / fs, np.zeros(30), np.zeros(30))], fs, source="mem")
    with pytest.raises(DatasetError, match=r"trajectory 'flat'.*rank deficient"):
        validate_for_basis(ds, "r,dr,d2r")
    short = Dataset([Trajectory("tiny", np.arange(3) / fs, ok[:3], ok[:3])], fs, source="mem")
    with pytest.raises(DatasetError, match=r"trajectory 'tiny': 3 samples.*more than 3"):
        validate_for_basis(short, "r,dr,d2r")


def test_reference_csv_with_and_without_ids(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("t,r\n0,0\n0.5,1\n1.0,2\n")
    ds = read_reference_csv(p)
    assert ds.sample_rate == pytest.approx(2.0) and ds.trajectories[0].f is None
    assert not ds.preprocessing["has_trajectory_id"]


def test_preprocess_lowpass_removes_noise_and_decimate_changes_rate(small_dataset):
    rng = np.random.default_rng(0)
    noisy = Dataset([Trajectory(t.trajectory_id, t.t, t.r + 1e-4 * rng.standard_normal(t.r.size), t.f)
                     for t in small_dataset.trajectories], small_dataset.sample_rate)
    filt = preprocess(noisy, lowpass_hz=20.0)
    # a dwell of 10 samples at the end is shorter than the filter's edge, 2 periods of 20 Hz: the end moves
    # the dwell of 10 samples at the end is shorter than the filter's edge, 2 periods of 20 Hz
    trimmed = filt.preprocessing["edge_trimmed"]
    assert trimmed["samples"] == 20 and trimmed["trajectories"] >= 1 and trimmed["left_out"] == []
    lengths = [(len(a), len(b)) for a, b in zip(filt.trajectories, noisy.trajectories)]
    assert sum(n == m - 20 for n, m in lengths) == trimmed["trajectories"] and all(n in (m, m - 20) for n, m in lengths)
    kept = len(filt.trajectories[0])
    err_noisy = np.std(noisy.trajectories[0].r[:kept] - small_dataset.trajectories[0].r[:kept])
    err_filt = np.std(filt.trajectories[0].r - small_dataset.trajectories[0].r[:kept])
    assert err_filt < 0.5 * err_noisy
    dec = preprocess(small_dataset, decimate=2)
    assert dec.sample_rate == pytest.approx(small_dataset.sample_rate / 2)
    assert len(dec.trajectories[0]) == (len(small_dataset.trajectories[0]) + 1) // 2
    with pytest.raises(DatasetError, match="cut-off") as refused:
        preprocess(small_dataset, lowpass_hz=small_dataset.sample_rate)
    assert "gain at DC" not in str(refused.value)  # the reason given is the lower bound's alone


@pytest.mark.parametrize("factor", [2, 4, 10, 100])
def test_decimation_passes_a_constant_exactly_and_the_passband_within_the_ripple(factor):
    """An even-order Chebyshev type I has the bottom of its ripple at DC: scipy's decimate reads 1.5 as 1.483."""
    from scipy import signal

    from pgnn_ffw_ros.core.data.preprocessing import DECIMATE_RIPPLE_DB, decimation_filter

    fs, n = 1000.0, 20_000
    t = np.arange(n) / fs
    held = np.full(n, 1.5)  # a joint held at 1.5 rad, a static force of 1.5 N
    slow = 1.5 + 0.2 * np.sin(2 * np.pi * 0.5 * t)  # far inside the passband at every factor
    out = preprocess(Dataset([Trajectory("held", t, held, held), Trajectory("slow", t, slow, slow)], fs),
                     decimate=factor)
    np.testing.assert_allclose(out.trajectories[0].r, 1.5, rtol=0, atol=1e-10)
    np.testing.assert_allclose(out.trajectories[0].f, 1.5, rtol=0, atol=1e-10)
    gain = 10 ** (2 * DECIMATE_RIPPLE_DB / 20)  # forward and backward: twice the ripple at most
    kept = len(out.trajectories[1])  # less the filter's edge where it ends moving
    middle = slice(n // (4 * factor), -n // (4 * factor))
    error = np.abs(out.trajectories[1].r - slow[::factor][:kept])[middle]
    assert np.max(error) <= (gain - 1) * np.max(np.abs(slow)) + 1e-9
    assert signal.decimate(held, factor, ftype="iir", zero_phase=True)[n // (2 * factor)] == pytest.approx(
        1.5 / gain, rel=1e-6)  # scipy's own, as it is: why the numerator is scaled
    sos = decimation_filter(factor)
    assert np.prod(np.sum(sos[:, :3], axis=1) / np.sum(sos[:, 3:], axis=1)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("share", [5e-324, 1e-300, 1e-12, 4.9e-5])
def test_a_cut_off_too_low_for_the_filter_is_refused(small_dataset, share):
    """Below ``MIN_LOWPASS_SHARE`` f_s the Butterworth loses its unit gain at DC or scipy fails (a model file
    that recorded 5e-324 Hz reached scipy's own ValueError before): a DatasetError names the range."""
    fs = small_dataset.sample_rate
    with pytest.raises(DatasetError, match=r"lowpass cut-off must be in \[5e-05 f_s, f_s/2\).*unit gain at DC"):
        preprocess(small_dataset, lowpass_hz=share * fs)


def _linear_axis_cut_mid_move(fs=1000.0, mass=2.0, damping=0.5):
    """A move of a linear axis, ``f = m r⁽²⁾ + c r⁽¹⁾`` exactly (eq. 3), cut off while it still moves."""
    from pgnn_ffw_ros.core.references import point_to_point
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    r = point_to_point(0.5, 0.5, 2.0, 20.0, 300.0, fs, rest_before=0.3)
    r = r[: int(0.6 * r.size)]  # mid-move
    d = discrete_derivatives(r, fs, 2)
    return Dataset([Trajectory("cut", np.arange(r.size) / fs, r, mass * d[2] + damping * d[1])], fs)


def _least_squares_theta(ds):
    from pgnn_ffw_ros.core.signals import discrete_derivatives

    M = np.vstack([np.column_stack(discrete_derivatives(tr.r, ds.sample_rate, 2)[1:]) for tr in ds.trajectories])
    return np.linalg.lstsq(M, np.concatenate([tr.f for tr in ds.trajectories]), rcond=None)[0]


def test_a_trajectory_that_ends_moving_loses_the_filters_edge_and_the_linear_dynamics_still_hold():
    """A zero-phase filter's output is off at a moving end, which no initial condition matches: the last
    EDGE_PERIODS of the cut-off: least squares on them took the mass of a linear axis to 0.14 for 2, without
    them 2.00001."""
    from pgnn_ffw_ros.core.data.preprocessing import EDGE_PERIODS, edge_samples, zero_phase_lowpass

    ds = _linear_axis_cut_mid_move()
    filtered = preprocess(ds, lowpass_hz=20.0)
    edge = edge_samples(20.0, 1000.0)
    assert edge == int(EDGE_PERIODS * 1000.0 / 20.0) == 100
    assert len(filtered.trajectories[0]) == len(ds.trajectories[0]) - edge
    assert filtered.preprocessing["edge_trimmed"] == {"samples": edge, "trajectories": 1, "left_out": []}
    damping, mass = _least_squares_theta(filtered)
    # the small damping is the edge's first casualty: 0.4934 (measured; 0.5028 with scipy's odd reflection)
    assert mass == pytest.approx(2.0, rel=1e-3) and damping == pytest.approx(0.5, rel=2e-2)
    # the same filter with its edge kept: the mass is far off
    tr = ds.trajectories[0]
    kept = Dataset([Trajectory("cut", tr.t, zero_phase_lowpass(tr.r, 20.0, 1000.0),
                               zero_phase_lowpass(tr.f, 20.0, 1000.0))], 1000.0)
    assert abs(_least_squares_theta(kept)[1] / 2.0 - 1.0) > 0.05, _least_squares_theta(kept)
    np.testing.assert_array_equal(filtered.trajectories[0].r, kept.trajectories[0].r[:-edge])
    # a move that ends at rest keeps every sample
    at_rest = _linear_axis_at_rest()
    out = preprocess(at_rest, lowpass_hz=20.0)
    assert "edge_trimmed" not in out.preprocessing and len(out.trajectories[0]) == len(at_rest.trajectories[0])


def test_an_effort_that_chatters_at_its_rests_is_low_passed_without_a_force_at_the_ends():
    """A PD loop on a quantised encoder chatters at rest (±12 N, sample to sample, on an 8 kHz axis). Reflected
    about its end sample, as scipy's sosfiltfilt continues a signal, the chatter became −15 N in the first
    filtered period, a force that was never applied; Gustafsson's initial conditions leave its mean."""
    from scipy import signal

    from pgnn_ffw_ros.core.data.preprocessing import FILTER_ORDER, GUST_MIN_SHARE, zero_phase_lowpass

    fs, cutoff, n = 8000.0, 51.0, 16_000
    chatter = 11.8 * np.tile([-1.0, 1.0, 0.0], n // 3 + 1)[:n]
    t = np.arange(n) / fs
    force = 3.0 * np.exp(-((t - 1.0) / 0.2) ** 2)  # a move's force between two rests
    out = zero_phase_lowpass(force + chatter, cutoff, fs)
    period = int(fs / cutoff)
    mean_chatter = float(np.mean(chatter))  # what a low-pass keeps of it
    for ends in (slice(0, period), slice(n - period, n)):
        np.testing.assert_allclose(out[ends], force[ends] + mean_chatter, rtol=0, atol=0.2)  # 0.06 and 0.11
    old = signal.sosfiltfilt(signal.butter(FILTER_ORDER, cutoff, fs=fs, output="sos"), force + chatter)
    assert np.max(np.abs(old[:period] - force[:period])) > 5.0  # the force that was never applied
    # away from the ends (where the old transient has died out), the two forms agree; a constant stays exact
    np.testing.assert_allclose(out[16 * period:-16 * period], old[16 * period:-16 * period], rtol=0, atol=1e-8)
    np.testing.assert_allclose(zero_phase_lowpass(np.full(n, 2.5), cutoff, fs), 2.5, rtol=1e-9, atol=0)
    # below GUST_MIN_SHARE f_s the sections run as before, to the bit
    low = 0.5 * GUST_MIN_SHARE * fs
    np.testing.assert_array_equal(zero_phase_lowpass(force + chatter, low, fs), signal.sosfiltfilt(
        signal.butter(FILTER_ORDER, low, fs=fs, output="sos"), force + chatter))
    # and so do orders above FILTER_ORDER, whose transfer functions lose more digits
    np.testing.assert_array_equal(zero_phase_lowpass(force + chatter, cutoff, fs, order=FILTER_ORDER + 2),
                                  signal.sosfiltfilt(signal.butter(FILTER_ORDER + 2, cutoff, fs=fs, output="sos"),
                                                     force + chatter))
    with pytest.raises(ValueError, match="needs at least 16 samples, got 15"):
        zero_phase_lowpass(np.zeros(15), cutoff, fs)


def test_a_non_finite_sample_is_named_before_anything_is_filtered():
    r = np.sin(np.arange(400) / 50.0)
    f = r.copy()
    f[100] = np.nan  # a Dataset built in code is not validated as a file is
    ds = Dataset([Trajectory("a", np.arange(400) / 1000.0, r, f)], 1000.0, source="mem")
    for how in (dict(lowpass_hz=50.0), dict(lowpass_hz="auto"), dict(decimate=2)):
        with pytest.raises(DatasetError, match=r"mem: trajectory 'a': f: sample 100 is nan"):
            preprocess(ds, **how)


def _linear_axis_at_rest(fs=1000.0):
    from pgnn_ffw_ros.core.references import point_to_point

    r = point_to_point(0.5, 0.5, 2.0, 20.0, 300.0, fs, rest_before=0.3, rest_after=0.3)
    return Dataset([Trajectory("rest", np.arange(r.size) / fs, r, np.zeros(r.size))], fs)


def test_a_trajectory_no_longer_than_twice_the_edge_that_ends_moving_is_left_out_and_all_of_them_refused():
    tr = _linear_axis_cut_mid_move().trajectories[0]
    short = Dataset([Trajectory("short", tr.t[:200], tr.r[200:400], tr.f[200:400])], 1000.0)  # starts moving at 100
    out = preprocess(Dataset([short.trajectories[0], tr], 1000.0), lowpass_hz=20.0)
    assert [t.trajectory_id for t in out.trajectories] == ["cut"]
    assert out.preprocessing["edge_trimmed"] == {"samples": 100, "trajectories": 1, "left_out": ["short"]}
    with pytest.raises(DatasetError, match=r"every trajectory ends moving.*\(100 samples, 2 periods of its 20 Hz "
                                           r"cut-off\).*\['short'\]"):
        preprocess(short, lowpass_hz=20.0)


def test_the_lowest_cut_off_keeps_the_unit_gain_at_dc(small_dataset):
    from pgnn_ffw_ros.core.data.preprocessing import MIN_LOWPASS_SHARE

    fs = small_dataset.sample_rate
    flat = Dataset([Trajectory(0, np.arange(4000) / fs, np.full(4000, 0.3), np.full(4000, -2.0))], fs)
    out = preprocess(flat, lowpass_hz=MIN_LOWPASS_SHARE * fs).trajectories[0]
    np.testing.assert_allclose(out.r, 0.3, rtol=1e-8)
    np.testing.assert_allclose(out.f, -2.0, rtol=1e-8)


def test_derivative_noise_measures_white_noise_and_a_quantum_against_their_closed_forms():
    from pgnn_ffw_ros.core.data.preprocessing import derivative_noise

    fs, n = 1000.0, 20_000
    t = np.arange(n) / fs
    smooth = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    sigma = 1e-6
    noisy = smooth + sigma * np.random.default_rng(3).standard_normal(n)
    est = derivative_noise(Dataset([Trajectory("a", t, noisy, smooth)], fs), 2)
    assert est["sigma"] == pytest.approx(sigma, rel=0.1) and est["quantum"] == 0.0
    d2 = np.diff(noisy, 2, prepend=[noisy[0], noisy[0]]) * fs ** 2
    # Noise variance 6 σ² f_s⁴ (the second difference of white noise) over the mean square of d2r.
    assert est["share"] == pytest.approx(6 * sigma ** 2 * fs ** 4 / np.mean(d2 ** 2), rel=0.2)
    q = 1e-5
    quantised = np.round(smooth / q) * q
    est = derivative_noise(Dataset([Trajectory("q", t, quantised, smooth)], fs), 2)
    assert est["quantum"] == pytest.approx(q, rel=1e-6) and est["sigma"] >= q / np.sqrt(12) * (1 - 1e-9)
    assert est["share"] > 0.05 and 0 < est["suggested_lowpass_hz"] < fs / 2
    clean = derivative_noise(Dataset([Trajectory("c", t, smooth, smooth)], fs), 2)
    assert clean["share"] < 1e-6 and clean["suggested_lowpass_hz"] is None


def test_kept_noise_is_what_the_zero_phase_low_pass_leaves_of_a_differentiated_white_noise():
    """The spectral integral against the filter itself, run on white noise (2**18 samples, seed fixed)."""
    from scipy import signal

    from pgnn_ffw_ros.core.data.preprocessing import FILTER_ORDER, kept_noise

    fs = 1000.0
    noise = np.random.default_rng(7).standard_normal(2 ** 18)
    for order in (1, 2):
        raw = np.mean(np.diff(noise, order) ** 2)
        for cutoff in (20.0, 100.0, 300.0):
            filtered = signal.sosfiltfilt(signal.butter(FILTER_ORDER, cutoff, fs=fs, output="sos"), noise)
            measured = np.mean(np.diff(filtered, order) ** 2) / raw
            assert kept_noise(cutoff, fs, order) == pytest.approx(measured, rel=0.05), (order, cutoff)
    assert kept_noise(499.0, fs, 2) == pytest.approx(1.0, abs=0.01)


def test_lowpass_auto_leaves_a_thousandth_of_the_noise_where_noise_dominates_the_derivative():
    """White noise 1000 times d2r's power: the cut-off is found on the filtered data, not on the noise-buried raw."""
    from scipy import signal

    from pgnn_ffw_ros.core.data.preprocessing import FILTER_ORDER, derivative_noise, kept_noise

    fs, n = 4000.0, 80_000
    t = np.arange(n) / fs
    smooth = 0.2 * (1 - np.cos(2 * np.pi * 0.5 * t))
    sigma = 1e-6
    noisy = smooth + sigma * np.random.default_rng(5).standard_normal(n)
    ds = Dataset([Trajectory("a", t, noisy, smooth)], fs)
    est = derivative_noise(ds, 2)
    cutoff = est["suggested_lowpass_hz"]
    d2_true = np.mean((np.diff(smooth, 2) * fs ** 2) ** 2)
    left = 6 * sigma ** 2 * fs ** 4 * kept_noise(cutoff, fs, 2)
    assert left / d2_true == pytest.approx(1e-3, rel=0.5)  # the target share, within the estimate's spread
    filtered = signal.sosfiltfilt(signal.butter(FILTER_ORDER, cutoff, fs=fs, output="sos"), noisy)
    residual = np.mean(((np.diff(filtered, 2) - np.diff(signal.sosfiltfilt(
        signal.butter(FILTER_ORDER, cutoff, fs=fs, output="sos"), smooth), 2)) * fs ** 2) ** 2)
    assert residual / d2_true < 2e-3
    after = derivative_noise(ds, 2, lowpass_hz=cutoff)
    assert after["share"] == pytest.approx(left / np.mean((np.diff(filtered, 2) * fs ** 2) ** 2), rel=0.2)


def test_lowpass_auto_on_a_trajectory_too_short_to_filter_says_how_to_train_unfiltered():
    fs = 1000.0
    t, short = np.arange(2000) / fs, np.arange(10) / fs
    coarse = [np.round(0.1 * np.sin(2 * np.pi * t) / 1e-5) * 1e-5, np.round((0.05 + 0.1 * short) / 1e-5) * 1e-5]
    ds = Dataset([Trajectory("a", t, coarse[0], coarse[0]), Trajectory("short", short, coarse[1], coarse[1])], fs)
    with pytest.raises(DatasetError, match=r"'short': too short to filter .*lowpass_hz auto chose \d+ Hz, as d2r of r "
                                           r"is \d+% noise: set lowpass_hz 0 to train unfiltered"):
        preprocess(ds, lowpass_hz="auto")
    assert preprocess(ds, lowpass_hz=None) is ds


def test_lowpass_auto_on_trajectories_shorter_than_its_filters_edge_says_what_it_chose():
    """100 samples of a 10 µm encoder, ending moving: auto's cut-off falls to the lowest, and the refusal says so."""
    fs = 1000.0
    t = np.arange(100) / fs
    r = np.round(0.5 * t ** 2 / 1e-5) * 1e-5
    ds = Dataset([Trajectory("a", t, r, r.copy())], fs)
    with pytest.raises(DatasetError, match=r"every trajectory ends moving .*set a higher lowpass_hz; lowpass_hz auto "
                                           r"chose [\d.]+ Hz, as d2r of r is \d+% noise: set lowpass_hz 0 to train "
                                           r"unfiltered"):
        preprocess(ds, lowpass_hz="auto")
    with pytest.raises(DatasetError, match=r"set a higher lowpass_hz$"):  # a cut-off given: nothing to explain
        preprocess(ds, lowpass_hz=0.05)
    assert len(preprocess(ds, lowpass_hz=None).trajectories) == 1
    # auto finds nothing to filter, and the anti-aliasing filter refuses a short one: a DatasetError, not a
    # TypeError of formatting a cut-off that auto did not choose
    t, short = np.arange(3000) / fs, np.arange(20) / fs
    clean = Dataset([Trajectory("a", t, np.sin(t), np.sin(t)), Trajectory("b", short, np.zeros(20), np.zeros(20))],
                    fs)
    with pytest.raises(DatasetError, match=r"^trajectory 'b': too short to filter \(.*\)$"):
        preprocess(clean, lowpass_hz="auto", decimate=2)


def test_lowpass_auto_leaves_clean_data_as_they_are(small_dataset):
    out = preprocess(small_dataset, lowpass_hz="auto")
    assert out.preprocessing["lowpass_hz"] is None and out.preprocessing["lowpass_auto"]["share"] < 1e-3
    for a, b in zip(out.trajectories, small_dataset.trajectories):
        np.testing.assert_array_equal(a.r, b.r)
        np.testing.assert_array_equal(a.f, b.f)


_ID = st.text(alphabet="ab1 é\"", min_size=0, max_size=5)
_LINE_END = st.sampled_from(["\n", "\r\n"])


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.tuples(_ID, st.integers(1, 3)), min_size=0, max_size=12), end=_LINE_END,
       blanks=st.sampled_from(["", "\n", "\n\n", "  \n", "\n1,0,0,0\n"]), block=st.sampled_from([8, 64, 1 << 22]),
       id_col=st.sampled_from([0, 3, None]),
       ragged=st.lists(st.tuples(st.integers(0, 40), st.sampled_from([-1, 1, 2])), max_size=2))
def test_the_byte_scan_of_ids_agrees_with_the_line_scan(tmp_path_factory, monkeypatch, rows, end, blanks, block,
                                                        id_col, ragged):
    """Both id scans give the same runs, or the byte scan hands the file to the line scan (any block size).

    ``ragged`` gives up to two lines fewer or more fields (both scans refuse the file: the csv module names the
    line), also when one line's extra field makes up for another's missing one.
    """
    from pgnn_ffw_ros.core.data import csv_format

    by_line_scan = csv_format._id_runs_by_line
    lines = []
    for tid, repeat in rows:
        for _ in range(repeat):
            fields = ["0.5", "1", "2"]
            if id_col is not None:
                fields.insert(id_col if id_col == 0 else len(fields), tid)
            lines.append(",".join(fields))
    for line, extra in ragged if lines else ():
        k = line % len(lines)
        lines[k] = lines[k] + ",3" * extra if extra > 0 else lines[k].rsplit(",", 1)[0]
    n_columns = 4 if id_col is not None else 3
    path = tmp_path_factory.mktemp("ids") / "ids.csv"
    path.write_bytes(("h" + ",h" * (n_columns - 1) + end + end.join(lines) + (end if lines else "") + blanks)
                     .encode("utf-8"))
    monkeypatch.setattr(csv_format, "_BLOCK", block)  # set again for every example: nothing else varies it
    by_line = csv_format._id_runs_by_line(path, id_col, n_columns)
    handed_over = []
    monkeypatch.setattr(csv_format, "_id_runs_by_line", lambda *a: handed_over.append(a) or by_line)
    assert csv_format._id_runs(path, id_col, n_columns) == by_line
    monkeypatch.setattr(csv_format, "_id_runs_by_line", by_line_scan)
    clean = (id_col is None or all(tid and set(tid) <= set("ab1é") for tid, _ in rows)) and blanks in ("", "\n", "\n\n")
    if clean and any(line.count(",") != n_columns - 1 for line in lines):
        assert by_line is None
    elif clean:
        assert not handed_over  # the byte scan settled it alone


_PLAIN_FIELD = st.one_of(st.floats(allow_nan=False, width=64).map(repr), st.integers(-10**20, 10**20).map(str))
#: Numbers that Python's float and numpy's parser may read apart, or that no parser reads.
_ODD_IDS = ["", '"a"', '"a', 'a"b', " a", "a b", "a\t", "é", "ä1", "日本", "x" * 17, "y" * 70]
_ODD_FIELDS = ["nan", "-inf", " 2 ", "+3", "1.", ".5", "1e5", "1_0", "0x10", "", "x", "١", "1e400", "-0.0", '"1"']


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.tuples(st.text(alphabet="ab1_-.", min_size=1, max_size=40), st.integers(1, 3),
                               st.lists(_PLAIN_FIELD, min_size=3, max_size=3)), min_size=1, max_size=10),
       end=st.sampled_from(["\n", "\r\n"]), id_col=st.sampled_from([0, 2, 3, None]), unused=st.booleans(),
       blanks=st.sampled_from(["", "\n", "\n\n"]),
       fault=st.sampled_from([None, "id", "id", "number", "number", "blank line", "lone CR", "ragged",
                              "spaces at the end"]),
       at=st.integers(0, 40), odd_id=st.sampled_from(_ODD_IDS), odd_number=st.sampled_from(_ODD_FIELDS),
       sample=st.sampled_from([64, 1 << 16]))
def test_the_one_pass_read_gives_the_csv_modules_table_or_hands_the_file_on(
        tmp_path_factory, monkeypatch, rows, end, id_col, unused, blanks, fault, at, odd_id, odd_number, sample):
    """Where the one-pass ``loadtxt`` read settles a file, its table is the csv module's, bit for bit.

    Files of plain numbers and ids of up to 40 bytes, with one fault or none: an empty, quoted or non-ASCII
    id, one with spaces, or one longer than the ids of the file's first line (``sample``: the bytes whose
    ids set the id field's width) or than any the byte scan takes; a number that Python and numpy may
    parse apart (``1_0``, Arabic digits, ``1e400``) or that neither reads; a blank line inside; a lone CR;
    a line with a field too many or too few; a line of spaces at the end.  Files without a fault are
    settled by it (so that it is not silently never taken).
    """
    from pgnn_ffw_ros.core.data import csv_format

    monkeypatch.setattr(csv_format, "_ID_SAMPLE", sample)  # set again for every example
    rows = [[tid, repeat, list(values)] for tid, repeat, values in rows]
    if fault == "id":
        rows[at % len(rows)][0] = odd_id
    elif fault == "number":
        rows[at % len(rows)][2][at % 3] = odd_number
    numbers = ["t", "r", "f"]
    header = numbers[:]
    if id_col is not None:
        header.insert(id_col, "trajectory_id")
    if unused:
        header.append("note")
    lines = []
    for tid, repeat, values in rows:
        fields = values + (["memo"] if unused else [])
        if id_col is not None:
            fields = fields[:id_col] + [tid] + fields[id_col:]
        lines += [",".join(fields)] * repeat
    k = at % len(lines)
    if fault == "ragged":
        lines[k] = lines[k] + ",3" if at % 2 else lines[k].rsplit(",", 1)[0]
    elif fault == "blank line":
        lines.insert(at % (len(lines) + 1), "")
    first = ",".join(header) + end
    text = first + end.join(lines) + end + blanks
    if fault == "lone CR":  # after the header, whose reading is not under test
        k = len(first) + at % (len(text) - len(first))
        text = text[:k] + "\r" + text[k:]
    elif fault == "spaces at the end":
        text += "  \n"
    path = tmp_path_factory.mktemp("one_pass") / "d.csv"
    path.write_bytes(text.encode("utf-8"))
    roles = {r: r for r in ("trajectory_id", "t", "r", "f")}
    header_read, index = csv_format._header(path, roles, ("t", "r", "f"))
    fast = csv_format._one_pass_table(path, header_read, index, roles)
    try:
        slow = csv_format._slow_table(path, header_read, index, roles)
    except DatasetError:
        slow = None
    always_fits = csv_format._id_field_width(0) - 1  # ids this long fit whatever the file's first ones
    if fault is None and (sample > len(text) or id_col is None or max(len(tid) for tid, _, _ in rows) <= always_fits):
        assert fast is not None
    if fast is None:
        return
    assert slow is not None, "the one-pass read took a file that the csv module refuses"
    assert fast.runs == slow.runs
    rows_read = len(slow.lines)
    np.testing.assert_array_equal(slow.lines, np.arange(rows_read) + 2)  # fast.lines None: row i on line i + 2
    for r in numbers:
        column = fast.numbers[r]
        assert column.shape == (rows_read,) and column.flags.aligned and column.strides[0] % 8 == 0  # from_numpy
        np.testing.assert_array_equal(column.view(np.int64), slow.numbers[r].view(np.int64))


def test_a_csv_file_gone_after_its_header_is_a_dataset_error(tmp_path, monkeypatch):
    """Removed (or made unreadable) between the header's read and the rows': the file's own refusal."""
    from pgnn_ffw_ros.core.data import csv_format

    header = csv_format._header

    def header_then_gone(path, *args, **kwargs):
        out = header(path, *args, **kwargs)
        path.unlink()
        return out

    monkeypatch.setattr(csv_format, "_header", header_then_gone)
    with pytest.raises(DatasetError, match=r"x\.csv: cannot open \(No such file or directory\)"):
        read_dataset(_write(tmp_path, HEADER + "a,0,0,0\na,0.1,1,1\n"))


def test_column_mix_ups_are_refused_with_their_cause(tmp_path):
    from pgnn_ffw_ros.core.data import DatasetOptions
    from pgnn_ffw_ros.core.data.csv_format import parse_columns
    from pgnn_ffw_ros.core.errors import OptionError

    body = "".join(f"{k / 100},{k},{k}\n" for k in range(5))
    # Two columns of one name: which is r is not known (the first one was taken before).
    with pytest.raises(DatasetError, match=r"column 'r' appears 2 times in the header, so which one is meant is not "
                                           r"known: rename the others$"):
        read_reference_csv(_write(tmp_path, "t,r,r\n" + body))
    with pytest.raises(DatasetError, match=r"the header is \['T', 'R', 'F'\] \(column names are case-sensitive: "
                                           r"the file has \['T', 'R', 'F'\]\)$"):
        read_dataset(_write(tmp_path, "T,R,F\n" + body))
    # One column for two roles (f := r) is a slip, refused with the options themselves.
    for text, pair in (("r=f", "r and f the same column 'f'"), ("r=pos,f=pos", "r and f the same column 'pos'"),
                       ("dr=v,d2r=v", "dr and d2r the same column 'v'")):
        with pytest.raises(OptionError, match=f"columns gives roles {pair}; each role needs its own$"):
            parse_columns(text)
        with pytest.raises(OptionError) as exc:
            DatasetOptions(columns=text)
        assert exc.value.option == "columns"
    assert parse_columns("r=dr")["r"] == "dr"  # the waypoint roles count only where they are given


@pytest.mark.parametrize("actual,hint", [
    (1.0, " (a factor of 1000: are its times in milliseconds? They must be in seconds)"),
    (1e-3, " (a factor of 1e6: are its times in microseconds? They must be in seconds)"),
    (1e-6 * 0.999, " (a factor of 1e9: are its times in nanoseconds? They must be in seconds)"),
    (500.0, ""),  # 2×: a real mismatch of rates, no unit to suspect
    (0.5, ""),
])
def test_a_rate_off_by_a_power_of_1000_names_the_time_unit(actual, hint):
    from pgnn_ffw_ros.core.timebase import check_rate

    with pytest.raises(DatasetError) as exc:
        check_rate(actual, 1000.0, what="the reference", expected_what="the model was trained", error=DatasetError)
    assert str(exc.value) == f"the reference is sampled at {actual:.9g} Hz but the model was trained at 1000 Hz{hint}"


def test_two_trajectories_of_one_id_are_refused():
    """Every report, fold and figure names a trajectory by its id: two of one id would merge or overwrite."""
    t = np.arange(10) / 100.0
    trajectories = [Trajectory("a", t, t, t), Trajectory("b", t, t, t), Trajectory("a", t, t, t)]
    with pytest.raises(DatasetError, match=r"^src: 2 trajectories share the id 'a'; each needs its own$"):
        Dataset(trajectories, 100.0, source="src")
    with pytest.raises(DatasetError, match=r"^dataset: 2 trajectories share"):  # built by hand, without a source
        Dataset(trajectories, 100.0)
