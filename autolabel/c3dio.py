"""C3D files through the `c3d` package.

`c3d.Reader` parses the header and the parameters of Intel, DEC and MIPS files. The frame block
is decoded here with numpy in one piece rather than with `Reader.read_frames`: that iterator works
frame by frame in Python, and it casts the float residual word to int32, so files whose residual
word is a huge float (Biogesta Saga-3RT, `sample_30/*.c3d`) would read as entirely invalid.

Writing keeps everything of the source file but the point data: `c3d.Writer` writes the header
and parameters, and the data block is prepared here (points, then the source's raw analog words).
"""
from __future__ import annotations

import copy
import io
import re
import struct
import warnings

import c3d
import numpy as np
from c3d.c3d import DEC_to_IEEE_BYTES

from autolabel.trial import Limits, Trial, TrialError

MODEL_OUTPUTS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS")
TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


class _Reader(c3d.Reader):
    """A `c3d.Reader` that trusts the header's analog samples per frame.

    `sample_11/evart.c3d` gives ANALOG:RATE 1000 Hz at 60 Hz (16.7 samples per frame) while its
    header and data block hold 17 samples per frame; `c3d.Reader` refuses the mismatch.
    """

    @property
    def analog_rate(self):
        rate = super().analog_rate
        if self.point_rate and rate / self.point_rate != self.header.analog_per_frame:
            return self.header.analog_per_frame * self.point_rate
        return rate


def _records(data: bytes) -> tuple[str, list[tuple[int, int, int, str, int]]]:
    """Byte order and records of the parameter section: (start, offset field, group, name, next).

    `group` is negative for a group record, as in the file; names keep their case.
    """
    start = (data[0] - 1) * 512
    order = ">" if data[start + 3] == c3d.PROCESSOR_MIPS else "<"
    end = start + 512 * data[start + 2]
    records, pos = [], start + 4
    while pos + 4 <= end:
        size, group = struct.unpack_from("bb", data, pos)
        if size == 0 or group == 0:
            break
        field = pos + 2 + abs(size)
        (offset,) = struct.unpack_from(order + "h", data, field)
        records.append((pos, field, group, data[pos + 2 : field].decode("latin-1"), field + offset))
        if offset <= 0:
            break
        pos = field + offset
    return order, records


def _unique_parameters(data: bytes) -> bytes:
    """The header and parameter section of `data`, each repeated parameter of a group reduced
    to its last copy.

    Vicon Plug-in Gait files (`btk-pig/*.c3d`) repeat the PROCESSING parameters (Bodymass, ...)
    once per processing run, and `c3d.Reader` refuses a repeated name. An earlier copy is hidden
    by extending the offset of the record before it over it; the last copy is the current one
    (ezc3d reads it so too).
    """
    order, records = _records(data)
    start = (data[0] - 1) * 512
    out, kept = bytearray(data[: max(512, start + 512 * data[start + 2])]), None
    last = {(group, name.upper()): i for i, (_, _, group, name, _) in enumerate(records)}
    for i, (pos, field, group, name, following) in enumerate(records):
        if group > 0 and last[group, name.upper()] != i and kept is not None:
            kept_field = records[kept][1]
            (offset,) = struct.unpack_from(order + "h", out, kept_field)
            struct.pack_into(order + "h", out, kept_field, offset + following - pos)
        else:
            kept = i
    return bytes(out)


def _open(data: bytes, name: str) -> _Reader:
    """A reader of the header and parameters (the data block is left to `_frame_block`)."""
    if len(data) < 512 or data[1] != 0x50:
        raise TrialError(f"{name}: not a C3D file (no C3D header)")
    if not (data[0] > 1 and (data[0] - 1) * 512 + 4 <= len(data)):
        raise TrialError(f"{name}: the C3D header puts the parameters at block {data[0]}, which the file lacks")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # c3d warns about every missing optional parameter
        return _Reader(io.BytesIO(_unique_parameters(data)))


def _strings(reader: c3d.Reader, key: str) -> list[str]:
    """A string-array parameter with its continuations (LABELS2, ...), as stripped strings."""
    values, n = [], 1
    while (param := reader.get(key + (str(n) if n > 1 else ""))) is not None:
        values += [s.replace("\x00", " ").strip() for s in np.ravel(param.string_array)]
        n += 1
    return values


def _to_mm(reader: c3d.Reader, name: str) -> float:
    units = _strings(reader, "POINT:UNITS")
    unit = units[0].lower() if units and units[0] else "mm"
    if unit not in TO_MM:
        raise TrialError(f"{name}: unknown POINT:UNITS {unit!r}")
    return TO_MM[unit]


def _frame_block(reader: c3d.Reader, data: bytes, name: str) -> np.ndarray:
    """The data block as float32 `[frames, words]`: per point x, y, z, residual word; then analog
    (a read-only view of `data` where it holds Intel floats already)."""
    is_float = reader.point_scale < 0
    frames = int(reader.frame_count)
    width = 4 * int(reader.point_used) + int(reader.analog_used) * int(reader.analog_per_frame)
    size = 4 if is_float else 2
    start = (int(reader.header.data_block) - 1) * 512
    raw = memoryview(data)[start : start + frames * width * size]
    if frames <= 0 or len(raw) < frames * width * size:
        held = len(raw) // (width * size) if width else 0
        raise TrialError(f"{name}: the data block holds {held} of {frames} frames (file truncated?)")
    if is_float and reader.proc_type == "DEC":
        words = DEC_to_IEEE_BYTES(raw)
    else:
        order = ">" if reader.proc_type == "MIPS" else "<"
        words = np.frombuffer(raw, order + ("f4" if is_float else "i2")).astype(np.float32, copy=False)
    return words.reshape(frames, width)


def read_c3d(name: str, data: bytes, with_outputs: bool = False, limits: Limits = Limits()) -> Trial:
    """The points of a C3D file in mm; model outputs (POINT:ANGLES, FORCES, ...) only if asked."""
    reader = _open(data, name)
    n_points = int(reader.point_used)
    if n_points == 0:
        raise TrialError(f"{name}: holds no 3D points")
    limits.check_size(name, int(reader.frame_count), n_points)
    labels = _strings(reader, "POINT:LABELS")
    if len(labels) < n_points:
        raise TrialError(f"{name}: POINT:LABELS names {len(labels)} of {n_points} points")
    words = _frame_block(reader, data, name)[:, : 4 * n_points].reshape(-1, n_points, 4)
    scale = 1.0 if reader.point_scale < 0 else float(reader.point_scale)
    points = words[..., :3].astype(np.float64)
    points *= scale * _to_mm(reader, name)
    x, y, z = (points[..., k] for k in range(3))
    # Invalid: a negative residual word, or the all-zero position some writers give gaps.
    invalid = np.signbit(words[..., 3]) | ((x == 0) & (y == 0) & (z == 0))
    points[invalid | ~(np.isfinite(x) & np.isfinite(y) & np.isfinite(z))] = np.nan
    outputs = set() if with_outputs else {s for key in MODEL_OUTPUTS for s in _strings(reader, "POINT:" + key)}
    keep = [i for i, label in enumerate(labels[:n_points]) if label not in outputs]
    subjects = _strings(reader, "SUBJECTS:NAMES")
    return Trial(
        labels=[labels[i] for i in keep],
        points=points if len(keep) == n_points else points[:, keep],
        rate=float(reader.point_rate),
        first_frame=int(reader.first_frame),
        name=name,
        subject=subjects[0] if subjects and subjects[0] else None,
        source=bytes(data),
    )


def _intel_bytes(param: c3d.Param, processor: str) -> bytes:
    """The value bytes of `param` in Intel order (`c3d.Writer` writes Intel files)."""
    size = abs(param.bytes_per_element)
    if processor == "DEC" and size == 4:
        return DEC_to_IEEE_BYTES(param.bytes).tobytes()
    if processor == "MIPS" and size in (2, 4):
        return np.frombuffer(param.bytes, f">u{size}").astype(f"<u{size}").tobytes()
    return param.bytes


def _set_strings(group, key: str, values: list[str], desc: str) -> None:
    """Store `values` as string array KEY (KEY2, ... past 255 entries), wide enough for all."""
    for old in [k for k in group.param_keys() if re.fullmatch(key + r"\d*", k)]:
        group.remove_param(old)
    encoded = [v.encode() for v in values]
    width = max([1] + [len(e) for e in encoded])
    for n, at in enumerate(range(0, len(encoded), 255), 1):
        chunk = encoded[at : at + 255]
        group.add_param(
            key + (str(n) if n > 1 else ""),
            desc=desc,
            bytes_per_element=-1,
            dimensions=[width, len(chunk)],
            bytes=b"".join(e.ljust(width) for e in chunk),
        )


def _fit(text: str, size: int) -> str:
    """`text` cut to at most `size` bytes of UTF-8 (as `c3d.Writer` encodes it)."""
    return text.encode()[:size].decode(errors="ignore")


class _BlockWriter(c3d.Writer):
    """A `c3d.Writer` that writes a prepared float32 data block.

    `Writer.write` keeps the parameters and header consistent (POINT:USED, FRAMES, DATA_START,
    the TRIAL frame range); its own frame loop would rescale analog samples through ANALOG:SCALE
    (NaN for channels with scale 0, as in `sample_03/gait-pig.c3d`) one frame at a time.
    """

    def __init__(self, block: np.ndarray, n_points: int, n_channels: int, rate: float):
        super().__init__(point_rate=rate)
        self._block = block
        per_frame = (block.shape[1] - 4 * n_points) // max(n_channels, 1)
        # write() takes only the sizes from the frames: points, [channels, samples], frame count.
        self._frames = [(np.empty((n_points, 5)), np.empty((n_channels, per_frame)))] * len(block)

    def copy_source(self, reader: c3d.Reader, data: bytes) -> None:
        """Take the header and every parameter of `reader` (read from `data`), in Intel byte order.

        `c3d` upper-cases parameter names; the file's own spelling (PROCESSING:Bodymass) is kept.
        Groups are numbered from 1, leaving ids for the three `c3d.Writer` may add (POINT, ANALOG,
        TRIAL); those that C3D cannot name (no name record, a name over 127 bytes) are left out. Parameter
        names and descriptions are cut to the 127 and 255 bytes that C3D allows.
        """
        spelling = {(group, name.upper()): name for _, _, group, name, _ in _records(data)[1]}
        self._header = copy.deepcopy(reader.header)
        self._header.parameter_block = 2
        if reader.proc_type != "INTEL":
            events = list(self._header.events)
            self._header.event_count, self._header.event_block = 0, b""
            if events:
                self._header.encode_events(events)
        self.remove_group("ANALOG")  # the empty one Writer() made
        named = [(i, g) for i, g in reader.group_listed() if g.name is not None and len(g.name.encode()) <= 127]
        for new_id, (group_id, group) in enumerate(named[:124], 1):  # ids go to 127
            new = self.add_group(new_id, group.name, _fit(group.desc, 255))
            for key, param in group.param_items():
                new.add_param(
                    key,
                    desc=_fit(param.desc, 255),
                    bytes_per_element=param.bytes_per_element,
                    dimensions=list(param.dimensions),
                    bytes=_intel_bytes(param, reader.proc_type),
                )
                new.get(key).name = _fit(spelling.get((group_id, key), key), 127)  # written; the key stays upper
        rate = np.float32(reader.analog_rate)  # consistent with the header (evart.c3d)
        self.analog_group.set("RATE", "Analog samples per second", 4, "<f", rate)

    def _write_frames(self, handle):
        handle.write(np.ascontiguousarray(self._block, "<f4").data)  # no copy of a float32 block
        self._pad_block(handle)


def c3d_bytes(trial: Trial) -> bytes:
    """A float C3D of the trial's points; everything else comes from `trial.source` if any."""
    frames, n_points = trial.points.shape[:2]
    if any(len(label.encode()) > 255 for label in trial.labels):
        raise TrialError(f"{trial.name}: a label is longer than the 255 bytes C3D allows")
    reader = _open(trial.source, trial.name) if trial.source is not None else None
    analog = np.zeros((frames, 0), np.float32)
    to_mm, scale, descriptions = 1.0, -1.0, {}
    if reader is not None:
        block = _frame_block(reader, trial.source, trial.name)
        if len(block) != frames:
            raise TrialError(f"{trial.name}: {frames} frames but its source has {len(block)}")
        analog = block[:, 4 * int(reader.point_used) :]
        if reader.point_scale >= 0 and reader.analog_format_unsigned:
            analog = np.where(analog < 0, analog + 65536, analog)
        to_mm = _to_mm(reader, trial.name)
        scale = -abs(float(reader.point_scale)) or -1.0
        descriptions = dict(zip(_strings(reader, "POINT:LABELS"), _strings(reader, "POINT:DESCRIPTIONS")))
    valid = np.isfinite(trial.points[..., 0]) & np.isfinite(trial.points[..., 1]) & np.isfinite(trial.points[..., 2])
    filled = trial.filled if trial.filled is not None else np.zeros(valid.shape, bool)
    block = np.zeros((frames, 4 * n_points + analog.shape[1]), np.float32)
    block[:, 4 * n_points :] = analog
    points = block[:, : 4 * n_points].reshape(frames, n_points, 4)
    np.divide(trial.points, to_mm, out=points[..., :3], casting="unsafe")  # in float64, stored as float32, no temporary
    # Residual word: 1 for a measured sample, 0 for a computed one, -1 (and position 0) for none.
    points[..., 3] = ~filled
    points[~valid] = (0.0, 0.0, 0.0, -1.0)

    n_channels = int(reader.analog_used) if reader is not None else 0
    writer = _BlockWriter(block, n_points, n_channels, trial.rate)
    if reader is not None:
        writer.copy_source(reader, trial.source)
    group = writer.point_group
    _set_strings(group, "LABELS", trial.labels, "Point labels")
    _set_strings(group, "DESCRIPTIONS", [descriptions.get(l, "") for l in trial.labels], "Point descriptions")
    group.set("SCALE", "Point data scaling factor", 4, "<f", np.float32(scale))
    writer.header.scale_factor = np.float32(scale)
    writer.set_start_frame(trial.first_frame)
    blocks = writer.parameter_blocks()
    if blocks > 255:
        raise TrialError(f"{trial.name}: the parameters of {n_points:,} points need {blocks} blocks of "
                         "512 bytes, more than the 255 a C3D file holds")
    out = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            writer.write(out)
        except struct.error as error:  # a field of the source's parameters that C3D cannot hold
            raise TrialError(f"{trial.name}: cannot be written as C3D ({error})") from error
    return out.getvalue()
