"""Fuzzing the readers: seeded mutations of real C3D and TRC files (truncations, bit flips, huge
counts in headers, NaN and Inf, mismatched parameter blocks) either read or raise TrialError
naming the file, each within 2 s and 200 MB; what reads can be written.

The batch runs in a child process (`python tests/test_fuzz.py DATA`), so that its memory is its
own: per file, the growth of the peak resident size (reset before each file through
/proc/self/clear_refs, after free memory is given back with malloc_trim).
"""
from __future__ import annotations

import ctypes
import json
import random
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from autolabel.c3dio import _records

SEED, PER_FORMAT = 14, 1100
MAX_SECONDS, MAX_MB = 2.0, 200.0
C3D_BASES = [
    "schreiber2019-walking/2014001/2014001_ST.c3d",  # Intel float, analog
    "c3d-samples/btk-pig/PiG_Calibration-FlatFoot-One.c3d",  # repeated parameters, model outputs
    "c3d-samples/sample_30/admarche2.c3d",  # float residual words
    "c3d-samples/sample_28/type1.C3D",  # no ANALOG:RATE
    "c3d-samples/sample_26/Capture0004.c3d",  # gaps as zero positions
    "c3d-samples/sample_03/gait-raw.c3d",  # DEC integer
    "c3d-samples/sample_11/evart.c3d",  # DEC, inconsistent analog rate
]
TRC_BASES = [
    "hamner2013-running/subject01/Run_2.trc",
    "hamner2013-running/subject02/static.trc",
    "opencap-lab-activities/subjectA/DJ1.trc",
]
TRC_ROWS = 60  # rows kept of each TRC base: its header and the first frames


def _param_records(data: bytes) -> list[tuple[int, int]]:
    """(offset field, value start) of each parameter record of a C3D file."""
    return [(field, field + 4 + data[field + 3]) for _, field, group, _, _ in _records(data)[1] if group > 0]


HUGE_WORDS = [0, 1, 2, 255, 0x7FFF, 0x8000, 0xFFFF]
ODD_FLOATS = [float("nan"), float("inf"), float("-inf"), 0.0, -1.0, 1e30, -1e30, 3.4e38]


def mutate_c3d(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One mutation of a C3D file: (what was done, the new bytes)."""
    out = bytearray(data)
    start = (data[0] - 1) * 512
    params_end = start + 512 * data[start + 2]
    kind = rng.choice(["truncate", "flip", "header", "parameter", "float", "structure"])
    if kind == "truncate":
        return kind, bytes(out[: rng.randrange(min(len(out), params_end + 4096) if rng.random() < 0.6 else len(out))])
    if kind == "flip":
        region = params_end if rng.random() < 0.7 else len(out)
        for _ in range(rng.choice([1, 2, 4, 8, 32])):
            out[rng.randrange(region)] ^= 1 << rng.randrange(8)
    elif kind == "header":  # counts, frame range, data block, analog samples per frame
        word = rng.choice([1, 2, 3, 4, 5, 8, 9])
        struct.pack_into("<H", out, 2 * word, rng.choice(HUGE_WORDS + [rng.randrange(65536)]))
    elif kind == "parameter":  # a parameter's value words (POINT:USED, FRAMES, RATE, ...)
        _, value = rng.choice(_param_records(data))
        if rng.random() < 0.5:
            struct.pack_into("<H", out, value, rng.choice(HUGE_WORDS))
        else:
            struct.pack_into("<f", out, value, rng.choice(ODD_FLOATS))
    elif kind == "float":  # NaN, Inf and huge values in the frame rate, the scale or the data
        for _ in range(rng.choice([1, 5, 50])):
            at = rng.choice([10, 12, 20]) if rng.random() < 0.3 else 4 * rng.randrange(params_end // 4, len(out) // 4)
            struct.pack_into("<f", out, at, rng.choice(ODD_FLOATS))
    else:  # parameter blocks that disagree with the header or with themselves
        records = _param_records(data)
        field, value = rng.choice(records)
        choice = rng.randrange(6)
        if choice == 0:
            out[start + 2] = rng.choice([0, 1, 255, rng.randrange(256)])  # number of blocks
        elif choice == 1:
            struct.pack_into("<h", out, field, rng.choice([-32768, -1, 1, 2, 32767, rng.randrange(-300, 300)]))
        elif choice == 2:
            out[field + 3] = rng.choice([0, 7, 255])  # dimensions
        elif choice == 3:
            out[start + 3] = rng.choice([84, 85, 86, 0])  # processor
        elif choice == 4:
            out[0] = rng.choice([0, 1, 3, 255])  # first parameter block
        else:  # a copy of a parameter record in place of another
            other, _ = rng.choice(records)
            size = rng.randrange(4, 64)
            out[field - 2 : field - 2 + size] = data[other - 2 : other - 2 + size]
    return kind, bytes(out)


ODD_NUMBERS = ["0", "-100", "inf", "-inf", "nan", "NaN", "1e309", "1e300", "", "abc", "1_0"]


def mutate_trc(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One mutation of a TRC file: (what was done, the new bytes)."""
    lines = data.split(b"\n")
    kind = rng.choice(["truncate", "flip", "counts", "numbers", "structure"])
    if kind == "truncate":
        return kind, data[: rng.randrange(len(data))]
    if kind == "flip":
        out = bytearray(data)
        for _ in range(rng.choice([1, 4, 16, 64])):
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        return kind, bytes(out)
    if kind == "counts":  # huge declared counts, many labels (a long label line), long rows, many rows
        choice = rng.randrange(4)
        if choice == 0:
            cells = lines[2].split(b"\t")
            cells[rng.randrange(len(cells))] = rng.choice([b"100000000", b"-1", b"99999999999999999999"])
            lines[2] = b"\t".join(cells)
        elif choice == 1:
            labels = (b"M%d" % i for i in range(rng.choice([900, 2000, 100_000])))
            lines[3] = lines[3].rstrip(b"\r\t") + b"\t\t\t" + b"\t\t\t".join(labels)
        elif choice == 2:
            row = rng.randrange(5, len(lines) - 1)
            lines[row] = lines[row].rstrip(b"\r") + b"\t1" * rng.choice([1000, 100_000])
        else:
            lines[5:] = lines[5:] + [lines[-2]] * rng.choice([100, 2000])
    elif kind == "numbers":  # rates and coordinates of NaN, Inf, zero, negative, not a number
        if rng.random() < 0.5:
            cells = lines[2].split(b"\t")
            cells[0] = rng.choice(ODD_NUMBERS).encode()
            lines[2] = b"\t".join(cells)
        for _ in range(rng.choice([1, 3, 20])):
            row = rng.randrange(6, len(lines) - 1)
            cells = lines[row].split(b"\t")
            cells[rng.randrange(len(cells))] = rng.choice(ODD_NUMBERS).encode()
            lines[row] = b"\t".join(cells)
    else:  # header lines dropped, repeated or swapped; labels that disagree with the columns
        choice = rng.randrange(4)
        if choice == 0:
            del lines[rng.randrange(5)]
        elif choice == 1:
            a, b = rng.randrange(6), rng.randrange(len(lines))
            lines[a], lines[b] = lines[b], lines[a]
        elif choice == 2:
            cells = lines[3].split(b"\t")
            lines[3] = b"\t".join(cells[: rng.randrange(len(cells))])
        else:
            lines.insert(rng.randrange(6, len(lines)), rng.choice(lines[:5]))
    return kind, b"\n".join(lines)


def _peak_rss_kb() -> int:
    return int(re.search(r"VmHWM:\s+(\d+)", Path("/proc/self/status").read_text()).group(1))


def _rss_kb() -> int:
    return int(re.search(r"VmRSS:\s+(\d+)", Path("/proc/self/status").read_text()).group(1))


def run(data_dir: Path, seed: int = SEED) -> dict:
    """Read every mutant, and write it as C3D if it reads; counts, the worst time and memory, and
    whatever was not TrialError."""
    from autolabel.io import read_trial, trial_bytes
    from autolabel.trial import TrialError

    rng = random.Random(seed)
    bases = [(p, (data_dir / p).read_bytes(), mutate_c3d) for p in C3D_BASES]
    bases += [(p, b"\n".join((data_dir / p).read_bytes().split(b"\n")[: 6 + TRC_ROWS]) + b"\n", mutate_trc)
              for p in TRC_BASES]
    for path, data, _ in bases:  # the bases themselves read (and warm up every code path)
        read_trial(path, data)
    result = {"tried": 0, "read": 0, "refused": 0, "not_written": 0, "worst_s": 0.0, "worst_mb": 0.0,
              "failures": []}
    libc = ctypes.CDLL("libc.so.6")
    c3ds, trcs = bases[: len(C3D_BASES)], bases[len(C3D_BASES) :]
    for i in range(PER_FORMAT * 2):
        group = trcs if i % 2 else c3ds
        path, data, mutate = group[i // 2 % len(group)]
        kind, mutant = mutate(data, rng)
        name = f"{Path(path).stem}-{i}-{kind}{Path(path).suffix}"
        libc.malloc_trim(0)
        Path("/proc/self/clear_refs").write_text("5")  # the peak resident size starts from now
        rss = _rss_kb()
        started = time.perf_counter()
        try:
            trial = read_trial(name, mutant)
        except TrialError as error:
            result["refused"] += 1
            if name not in str(error):
                result["failures"].append(f"{name}: the error does not name the file: {error}")
        except Exception as error:  # noqa: BLE001 - exactly what the test looks for
            result["failures"].append(f"{name}: {type(error).__name__}: {error}")
        else:
            result["read"] += 1
            points = trial.points
            if not (points.shape == (trial.n_frames, len(trial.labels), 3) and points.dtype == float
                    and 0 < trial.rate < float("inf") and not (np.abs(points) > 1e6).any()):
                result["failures"].append(f"{name}: read as {points.shape} {points.dtype} at {trial.rate} Hz")
            try:
                trial_bytes(trial, "c3d")  # the worker writes what it labelled so
            except TrialError:
                result["not_written"] += 1
            except Exception as error:  # noqa: BLE001
                result["failures"].append(f"{name} as C3D: {type(error).__name__}: {error}")
        seconds = time.perf_counter() - started
        megabytes = (_peak_rss_kb() - rss) / 2**10
        if seconds > MAX_SECONDS or megabytes > MAX_MB:
            result["failures"].append(f"{name}: {seconds:.2f} s, {megabytes:.0f} MB")
        result["tried"] += 1
        result["worst_s"] = max(result["worst_s"], seconds)
        result["worst_mb"] = max(result["worst_mb"], megabytes)
    return result


def test_mutated_files_read_or_raise_trial_error_within_bounds(data, capsys):
    child = subprocess.run([sys.executable, __file__, str(data)], capture_output=True, text=True,
                           timeout=600)
    assert child.returncode == 0, child.stderr
    result = json.loads(child.stdout.splitlines()[-1])
    with capsys.disabled():
        print(f"\nfuzz: {result['tried']} files tried, {result['read']} read, {result['refused']} refused, "
              f"{result['not_written']} read but not writable as C3D; "
              f"worst {result['worst_s']:.3f} s and {result['worst_mb']:.1f} MB per file")
    assert not result["failures"], "\n".join(result["failures"][:20])
    assert result["tried"] >= 2000 and result["read"] > 200 and result["refused"] > 200


if __name__ == "__main__":
    print(json.dumps(run(Path(sys.argv[1]), *map(int, sys.argv[2:]))))
