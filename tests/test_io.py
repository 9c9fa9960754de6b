"""Reading and writing trials: C3D and TRC, checked against the real files and against ezc3d."""
import dataclasses
import io
import re
import struct
import warnings

import c3d
import ezc3d
import numpy as np
import pytest

from autolabel.io import read_trial, trial_bytes, write_trial
from autolabel.trial import Limits, Trial, TrialError

# ezc3d 1.7.2 misreads these: evart.c3d with 16 analog samples per frame where its header and
# data hold 17, and the sample_28 files (no ANALOG:RATE) without their 6 analog words per frame,
# so that every frame after the first is shifted.
EZC3D_MISREADS = {"evart.c3d", "type1.C3D", "dynamic.C3D", "standing.C3D"}


def ez_points(path):
    """ezc3d's reading of a C3D file: (the ezc3d object, labels, points [frames, points, 3])."""
    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    labels = [s.strip() for key in ("LABELS", "LABELS2") if key in point for s in point[key]["value"]]
    return c, labels, c["data"]["points"][:3].transpose(2, 1, 0)


def assert_matches_ezc3d(path, trial):
    """Where our trial has a sample ezc3d has it too, at the same place; gaps are ezc3d's or (0, 0, 0)."""
    _, labels, points = ez_points(path)
    columns, i = [], 0  # our labels are ezc3d's in order, less the model outputs
    for label in trial.labels:
        i = labels.index(label, i) + 1
        columns.append(i - 1)
    a, b = trial.points, points[:, columns]
    valid = np.isfinite(a).all(axis=2)
    np.testing.assert_allclose(a[valid], b[valid], rtol=0, atol=1e-3, err_msg=path.name)
    assert np.all((b[~valid] == 0) | np.isnan(b[~valid])), path.name


def test_every_c3d_sample_is_read_or_refused(data):
    refused = {}
    paths = sorted(p for p in (data / "c3d-samples").rglob("*") if p.suffix.lower() == ".c3d")
    assert len(paths) >= 30
    for path in paths:
        try:
            trial = read_trial(path)
        except TrialError as error:
            assert path.name in str(error)
            refused[path.name] = str(error)
            continue
        frames = trial.n_frames
        assert frames > 0 and trial.points.shape == (frames, len(trial.labels), 3), path.name
        assert trial.points.dtype == np.float64 and not np.isinf(trial.points).any(), path.name
        gaps = np.isnan(trial.points)
        assert np.array_equal(gaps.any(axis=2), gaps.all(axis=2)), path.name
        assert not (trial.points == 0).all(axis=2).any(), path.name  # (0, 0, 0) is a gap
        assert trial.name == path.name and trial.rate > 0 and trial.vertical is None
        assert trial.source == path.read_bytes()
        if path.name not in EZC3D_MISREADS:
            assert_matches_ezc3d(path, trial)
    assert not refused, refused


def test_gaps_given_as_zero_positions_are_nan(data):
    """sample_26 gives gaps as (0, 0, 0) with a residual word of 65535.0, not negative."""
    path = data / "c3d-samples" / "sample_26" / "Walking_Hybrid_1_1.c3d"
    _, labels, points = ez_points(path)
    zero = (points == 0).all(axis=2)
    assert zero.mean() > 0.2
    assert np.isnan(read_trial(path).points[zero]).all()


@pytest.mark.parametrize("name", ["sample_28/type1.C3D", "sample_03/gait-pig.c3d", "sample_04/sub_labels.c3d"])
def test_reads_like_the_c3d_package(data, name):
    """Float Intel and integer DEC files (POINT:SCALE applied) agree with c3d.Reader.read_frames."""
    path = data / "c3d-samples" / name
    trial = read_trial(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(io.BytesIO(path.read_bytes()))
        frames = np.array([points for _, points, _ in reader.read_frames()])
    labels = [s.strip() for s in reader.point_labels]
    expected = frames[:, [labels.index(label) for label in trial.labels], :3].astype(np.float64)
    expected[frames[:, [labels.index(label) for label in trial.labels], 3] < 0] = np.nan
    expected[(expected == 0).all(axis=2)] = np.nan
    np.testing.assert_allclose(trial.points, expected, rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize(
    "name, frames",
    [("sample_11/evart.c3d", 243), ("btk-pig/PiG_Calibration-FlatFoot-One.c3d", 1), ("btk-pig/PiG_Motion-FlatFoot-One.c3d", 255)],
)
def test_files_the_c3d_package_refuses_are_read(data, name, frames):
    path = data / "c3d-samples" / name
    trial = read_trial(path)
    assert trial.n_frames == frames and len(trial.labels) > 10
    assert np.isfinite(trial.points).all(axis=2).mean() > 0.5
    if path.name == "evart.c3d":
        # Laid out with 16 analog samples per frame (ANALOG:RATE) the frames would be garbage.
        step = np.linalg.norm(np.diff(trial.points, axis=0), axis=2)
        assert np.nanmax(step) < 100 and np.nanmedian(step) < 30  # mm per frame at 60 Hz
    else:
        assert "LASI" in trial.labels and trial.subject == "ANTO_M"
        assert_matches_ezc3d(path, trial)


@pytest.mark.parametrize("name", ["btk-pig/PiG_Motion-FlatFoot-One.c3d", "sample_03/gait-pig-nz.c3d"])
def test_model_outputs_are_left_out(data, name):
    path = data / "c3d-samples" / name
    c, labels, points = ez_points(path)
    point = c["parameters"]["POINT"]
    outputs = {s.strip() for key in ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS") if key in point for s in point[key]["value"]}
    assert "LHipAngles" in outputs and "LHipAngles" in labels
    trial = read_trial(path)
    assert not outputs & set(trial.labels)
    assert [label for label in labels if label not in outputs] == trial.labels
    chosen = read_trial(path, markers=["LHipAngles", "LASI"])
    assert chosen.labels == ["LHipAngles", "LASI"]
    np.testing.assert_allclose(chosen.points[:, 0], points[:, labels.index("LHipAngles")], atol=1e-3)


def test_markers_picks_labels_in_order(data):
    path = data / "schreiber2019-walking" / "2014001" / "2014001_C4_05.c3d"
    full = read_trial(path)
    markers = [full.labels[5], full.labels[0], full.labels[3]]
    trial = read_trial(path, markers=markers)
    assert trial.labels == markers
    np.testing.assert_array_equal(trial.points, full.points[:, [5, 0, 3]])
    with pytest.raises(TrialError, match=r"2014001_C4_05\.c3d.*NOPE, ALSO_NOT"):
        read_trial(path, markers=[full.labels[0], "NOPE", "ALSO_NOT"])


def test_trc_running_trial(data):
    trial = read_trial(data / "hamner2013-running" / "subject01" / "Run_2.trc")
    assert len(trial.labels) == 42 and trial.labels[0] == "RASI" and trial.labels[-1] == "LASI"
    assert trial.rate == 100 and trial.first_frame == 9 and trial.n_frames == 547
    assert trial.name == "Run_2.trc" and trial.source is None and not np.isnan(trial.points).any()
    np.testing.assert_allclose(trial.points[0, 0], [1078.582482, 1079.175523, -235.580690])
    np.testing.assert_allclose(trial.points[0, 1], [938.981736, 1134.131859, -429.375621])
    np.testing.assert_allclose(trial.points[-1, -1], [1041.847991, 1097.216710, -466.157087])


def test_trc_in_metres_with_gaps_is_read_in_mm(tmp_path):
    text = (
        "PathFileType\t4\t(X/Y/Z)\tm.trc\r\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\r\n"
        "50\t50\t2\t2\t m \t50\t3\t2\r\n"
        "Frame#\tTime\tA\t\t\tB\t\t\r\n"
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\r\n"
        "\r\n"
        "3\t0.04\t1.5\t-0.25\t0.001\t\t\t\t\r\n"
        "4\t0.06\t1.5\t-0.25\t0.002\t0.1\t0.2\t0.3\t\r\n"
    )
    (tmp_path / "m.trc").write_text(text)
    trial = read_trial(tmp_path / "m.trc")
    assert trial.labels == ["A", "B"] and trial.rate == 50 and trial.first_frame == 3
    np.testing.assert_allclose(trial.points[0, 0], [1500, -250, 1])
    np.testing.assert_allclose(trial.points[1, 1], [100, 200, 300])
    assert np.isnan(trial.points[0, 1]).all()


def labelled(trial, seed=0):
    """The trial as the labeller returns it: points shuffled and renamed, gaps, filled samples, `*N` extras."""
    rng = np.random.default_rng(seed)
    frames, n, _ = trial.points.shape
    order = rng.permutation(n)
    points = np.concatenate([trial.points[:, order], rng.normal(500, 100, (frames, 2, 3))], axis=1)
    points[rng.random(points.shape[:2]) < 0.1] = np.nan
    filled = (rng.random(points.shape[:2]) < 0.1) & np.isfinite(points).all(axis=2)
    labels = [trial.labels[i] + "_renamed" for i in order] + ["*0", "*1"]
    return dataclasses.replace(trial, labels=labels, points=points, filled=filled)


def same_value(a, b):
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and (np.allclose(a, b, rtol=1e-6) if a.dtype.kind == "f" else np.array_equal(a, b))
    return a == b


@pytest.mark.parametrize(
    "name",
    [
        "schreiber2019-walking/2014001/2014001_C4_05.c3d",  # float, analog, force plates, events
        "c3d-samples/sample_32/vicon_zerowire.c3d",  # float, analog, force plates, events, subjects
        "c3d-samples/sample_03/gait-pig.c3d",  # DEC integer, analog channels of scale 0
        "c3d-samples/btk-pig/PiG_Motion-FlatFoot-One.c3d",  # repeated PROCESSING parameters
    ],
)
def test_labelled_c3d_keeps_the_source(data, tmp_path, name):
    source = data / name
    trial = labelled(read_trial(source))
    out = tmp_path / "labelled.c3d"
    write_trial(out, trial)

    original, _, _ = ez_points(source)
    written, labels, points = ez_points(out)
    assert labels == trial.labels
    valid = np.isfinite(trial.points).all(axis=2)
    np.testing.assert_array_equal(points[valid], trial.points[valid].astype(np.float32))
    assert np.isnan(points[~valid]).all()
    residuals = written["data"]["meta_points"]["residuals"][0].T
    assert (residuals[valid & trial.filled] == 0).all() and (residuals[~valid] < 0).all()
    # Measured samples carry residual 1 in the word's low byte (the c3d package reads it so;
    # ezc3d 1.7.2 takes the low byte for the camera mask, in Vicon's own files too).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        words = np.array([p[:, 3] for _, p, _ in c3d.Reader(io.BytesIO(out.read_bytes())).read_frames()])
    assert (words[valid & ~trial.filled] > 0).all() and (words[valid & trial.filled] == 0).all()

    assert written["header"]["points"]["first_frame"] == original["header"]["points"]["first_frame"]
    assert points.shape[0] == original["data"]["points"].shape[2]
    assert written["parameters"]["POINT"]["RATE"]["value"] == original["parameters"]["POINT"]["RATE"]["value"]
    np.testing.assert_array_equal(written["data"]["analogs"], original["data"]["analogs"])
    for group, params in original["parameters"].items():
        if group in ("POINT", "TRIAL"):
            continue
        for key, param in params.items():
            if key != "__METADATA__":
                assert same_value(written["parameters"][group][key]["value"], param["value"]), (group, key)
    assert {"FORCE_PLATFORM", "EVENT", "ANALOG"} <= set(written["parameters"]) or "gait-pig" in name

    back = read_trial(out)
    assert back.labels == trial.labels and back.first_frame == trial.first_frame and back.rate == trial.rate
    np.testing.assert_allclose(back.points, trial.points, rtol=1e-6, atol=1e-3)


def test_labelled_evart_gets_a_consistent_analog_rate(data, tmp_path):
    source = data / "c3d-samples" / "sample_11" / "evart.c3d"
    trial = labelled(read_trial(source))
    write_trial(tmp_path / "evart.c3d", trial)
    written, labels, points = ez_points(tmp_path / "evart.c3d")
    assert labels == trial.labels and points.shape[0] == 243
    assert written["parameters"]["ANALOG"]["RATE"]["value"][0] == 17 * 60
    assert written["data"]["analogs"].shape == (1, 28, 243 * 17)


def test_trc_round_trip(data, tmp_path):
    trial = labelled(read_trial(data / "hamner2013-running" / "subject01" / "Run_2.trc"))
    write_trial(tmp_path / "out.TRC", trial)
    text = (tmp_path / "out.TRC").read_text().splitlines()
    assert text[0] == "PathFileType\t4\t(X/Y/Z)\tout.TRC" and text[2].startswith("100\t100\t547\t42\tmm\t")
    back = read_trial(tmp_path / "out.TRC")
    assert back.labels == trial.labels[:-2] and back.rate == 100 and back.first_frame == 9
    np.testing.assert_allclose(back.points, trial.points[:, :-2], rtol=0, atol=1e-6)


def test_trc_trial_as_c3d(data, tmp_path):
    trial = labelled(read_trial(data / "hamner2013-running" / "subject01" / "Run_2.trc"))
    write_trial(tmp_path / "run.c3d", trial)
    written, labels, points = ez_points(tmp_path / "run.c3d")
    assert labels == trial.labels and written["parameters"]["POINT"]["RATE"]["value"][0] == 100
    assert written["header"]["points"]["first_frame"] + 1 == 9 and written["data"]["analogs"].size == 0
    valid = np.isfinite(trial.points).all(axis=2)
    np.testing.assert_array_equal(points[valid], trial.points[valid].astype(np.float32))


def test_long_labels_and_many_points_are_written():
    labels = [f"a_rather_long_marker_label_{i:03d}" for i in range(300)]
    points = np.arange(2 * 300 * 3, dtype=float).reshape(2, 300, 3) + 1
    data = trial_bytes(Trial(labels=labels, points=points, rate=120.0, first_frame=5, name="x.c3d"), "c3d")
    back = read_trial("x.c3d", data)
    assert back.labels == labels and back.first_frame == 5 and back.rate == 120
    np.testing.assert_array_equal(back.points, points)


def test_a_long_capture_reads_back_exactly():
    """30,000 frames of 40 points with gaps (the reading speed is in bench.labelling)."""
    rng = np.random.default_rng(1)
    points = rng.normal(0, 500, (30000, 40, 3))
    points[rng.random((30000, 40)) < 0.05] = np.nan
    data = trial_bytes(Trial([f"M{i}" for i in range(40)], points, rate=200.0), "c3d")
    trial = read_trial("big.c3d", data)
    np.testing.assert_allclose(trial.points, points.astype(np.float32), rtol=0, atol=0)


def test_a_trial_in_metres_whose_units_say_mm_is_refused(data):
    """A TRC of metres whose header said mm was labelled as "0.0 % of samples labelled" and
    trained on; every reader now refuses it, naming the file and the setting to fix."""
    run = read_trial(data / "hamner2013-running" / "subject01" / "Run_3.trc")
    metres = dataclasses.replace(run, points=run.points / 1000)
    with pytest.raises(TrialError, match=r"^Run_3\.trc: the points span only 1\.\d+ mm: values in metres .*"
                                         r"\(set Units to m\)$"):
        read_trial("Run_3.trc", trial_bytes(metres, "trc"))
    with pytest.raises(TrialError, match=r"^Run_3\.c3d: the points span only .*\(set POINT:UNITS to m\)$"):
        read_trial("Run_3.c3d", trial_bytes(metres, "c3d"), markers=run.labels)  # as training reads it
    far = trc_text(["A", "B"], ["1\t0\t0\t0\t0\t90000\t0\t0"])
    with pytest.raises(TrialError, match=r"far\.trc: the points span 90 m: values in mm .*\(set Units to mm\)"):
        read_trial("far.trc", far)
    assert read_trial("one.trc", trc_text(["A"], ["1\t0\t1\t2\t3"])).labels == ["A"]  # nothing to measure


def cut(path, size):
    return path.read_bytes()[:size]


@pytest.mark.parametrize(
    "name, make",
    [
        ("junk.c3d", lambda data: b"this is not a c3d file at all " * 40),
        ("empty.c3d", lambda data: b""),
        ("cut_parameters.c3d", lambda data: cut(data / "c3d-samples/sample_32/vicon_zerowire.c3d", 700)),
        ("cut_frames.c3d", lambda data: cut(data / "c3d-samples/sample_32/vicon_zerowire.c3d", 60000)),
        ("cut_dec.c3d", lambda data: cut(data / "c3d-samples/sample_03/gait-pig.c3d", 30000)),
        ("junk.trc", lambda data: b"\x00\xff garbage\n" * 10),
        ("words.trc", lambda data: cut(data / "hamner2013-running/subject01/Run_2.trc", 2000).replace(b"1078", b"abcd")),
        ("text.trc", lambda data: "PathFileType\t4\nDataRate\tUnits\n100\tfurlong\nFrame#\tTime\tA\n\n".encode()),
    ],
)
def test_bad_files_raise_trial_error_naming_the_file(data, name, make):
    with pytest.raises(TrialError, match=name.replace(".", r"\.")):
        read_trial(f"some/folder/{name}", make(data))


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(TrialError, match=rf"^{re.escape(str(tmp_path))}/absent\.c3d: no such file$"):
        read_trial(tmp_path / "absent.c3d")
    with pytest.raises(TrialError, match=r"trial\.csv: unknown format"):
        read_trial("trial.csv", b"1,2,3")


def trc_text(labels: list[str], rows: list[str], rate: str = "100") -> bytes:
    """A TRC file of `labels` (mm) whose rows are given as text."""
    header = [
        "PathFileType\t4\t(X/Y/Z)\tx.trc",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t{len(rows)}\t{len(labels)}\tmm\t{rate}\t1\t{len(rows)}",
        "Frame#\tTime\t" + "\t\t\t".join(labels),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(labels) + 1)),
        "",
    ]
    return ("\n".join(header + rows) + "\n").encode()


def test_a_trc_naming_100000_labels_is_refused_before_its_rows_are_parsed():
    """Defect 2 of issue 14: 892 KB on disk took 2.6 GB to parse."""
    import tracemalloc

    data = trc_text([f"M{i}" for i in range(100_000)], [f"{f}\t{f / 100}\t1\t2\t3" for f in range(1, 301)])
    tracemalloc.start()
    with pytest.raises(TrialError, match=r"labels\.trc: 100,000 points per frame, more than the limit of 1,000"):
        read_trial("labels.trc", data)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20 * len(data)


@pytest.mark.parametrize("rate", ["0", "-100", "inf", "nan"])
def test_trc_rates_that_are_not_positive_and_finite_are_refused(rate):
    data = trc_text(["A"], ["1\t0\t1\t2\t3", "2\t0.01\t1\t2\t3"], rate=rate)
    with pytest.raises(TrialError, match=rf"rate\.trc: rate {float(rate)} Hz"):
        read_trial("rate.trc", data)


@pytest.mark.parametrize("value", ["-inf", "1e300"])
def test_infinite_and_huge_coordinates_are_refused_naming_marker_and_frame(value):
    data = trc_text(["A", "B"], ["1\t0\t1\t2\t3\t4\t5\t6", f"2\t0.01\t1\t2\t3\t4\t{value}\t6"])
    with pytest.raises(TrialError, match=rf"big\.trc: coordinate {re.escape(str(float(value)))} of 'B' in frame 2 is beyond 1e\+06 mm"):
        read_trial("big.trc", data)


def test_a_first_frame_c3d_cannot_hold_is_refused():
    data = trc_text(["A"], ["-5\t0\t1\t2\t3"])
    with pytest.raises(TrialError, match=r"frame\.trc: first frame -5"):
        read_trial("frame.trc", data)


def with_rate(data: bytes, rate: float) -> bytes:
    """A float Intel C3D file with its header and POINT:RATE set to `rate`."""
    from autolabel.c3dio import _records

    records = _records(data)[1]
    point = next(-group for _, _, group, name, _ in records if name == "POINT")
    field = next(f for _, f, group, name, _ in records if (group, name) == (point, "RATE"))
    out = bytearray(data)
    struct.pack_into("<f", out, 20, rate)
    struct.pack_into("<f", out, field + 4 + data[field + 3], rate)
    return bytes(out)


def test_a_c3d_rate_of_inf_is_refused():
    data = trial_bytes(Trial(["A"], np.ones((3, 1, 3)), rate=100.0, name="x.c3d"), "c3d")
    assert read_trial("x.c3d", with_rate(data, 200.0)).rate == 200
    with pytest.raises(TrialError, match=r"inf\.c3d: rate inf Hz"):
        read_trial("inf.c3d", with_rate(data, float("inf")))


def test_a_c3d_of_10000_points_is_refused_by_the_reader_and_by_the_writer():
    """Defect 3 of issue 14: it labelled for a minute, then failed writing its parameters."""
    labels = [f"a_rather_long_point_label_{i}" for i in range(10_000)]
    many = Trial(labels, np.full((2, 10_000, 3), np.arange(10_000.0)[:, None]), rate=100.0, name="many.c3d")
    with pytest.raises(TrialError, match=r"many\.c3d: the parameters of 10,000 points need \d+ blocks"):
        trial_bytes(many, "c3d")
    data = trial_bytes(dataclasses.replace(many, labels=[f"*{i}" for i in range(10_000)]), "c3d")
    with pytest.raises(TrialError, match=r"many\.c3d: 10,000 points per frame, more than the limit of 1,000"):
        read_trial("many.c3d", data)
    assert read_trial("many.c3d", data, limits=Limits(max_points=10_000)).points.shape == (2, 10_000, 3)


@pytest.mark.parametrize("name, limits, message", [
    ("hamner2013-running/subject01/Run_2.trc", Limits(max_frames=546), r"Run_2\.trc: 547 frames, more than the limit of 546"),
    ("hamner2013-running/subject01/Run_2.trc", Limits(max_points=41), r"Run_2\.trc: 42 points per frame, more than the limit of 41"),
    ("hamner2013-running/subject01/Run_2.trc", Limits(max_samples=547 * 42 - 1),
     r"Run_2\.trc: 547 frames of 42 points, more than the limit of 22,973 samples"),
    ("hamner2013-running/subject01/Run_2.trc", Limits(max_rate=99), r"Run_2\.trc: rate 100\.0 Hz \(expected more than 0 and at most 99\)"),
    ("hamner2013-running/subject01/Run_2.trc", Limits(max_coordinate=1000), r"Run_2\.trc: coordinate 1078\.58\d* of 'RASI' in frame 9 is beyond 1000 mm"),
    ("c3d-samples/sample_26/Capture0008_Standing.c3d", Limits(max_frames=2399), r"Standing\.c3d: 2,400 frames, more than the limit of 2,399"),
])
def test_captures_over_the_limits_are_refused(data, name, limits, message):
    with pytest.raises(TrialError, match=message):
        read_trial(data / name, limits=limits)
