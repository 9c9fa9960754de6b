"""The Labeller's parameters, each declared once: training parameters, frozen into a model, and
labelling options, chosen per labelling. The API schema and the command-line options derive
from these declarations; `check` validates a value against them (as scikit-learn's
`_parameter_constraints`)."""
from __future__ import annotations

import dataclasses
import functools
import numbers
import operator
import types
import typing
from dataclasses import dataclass, field
from typing import Any

from autolabel.trial import TrialError


class ParameterError(TrialError, ValueError):
    """A parameter or option outside its declared type or range."""


def param(default: Any, help: str, *, length: tuple[int, int] | None = None, **bounds: float) -> Any:
    """A declared parameter: default, one-line help and bounds (`ge`, `gt`, `le`, `lt`, as
    pydantic's Field takes them); for a tuple, the bounds hold per item and `length` is its
    (shortest, longest)."""
    return field(default=default, metadata={"help": help, "bounds": bounds, "length": length})


@dataclass(kw_only=True, eq=False)
class TrainingParams:
    """What a model is trained with; frozen into it."""

    markers: list[str] | None = param(None, "marker set, in order (default: the labels common to all training trials)")
    vertical: int | None = param(None, "vertical axis index, 0-2 (default: the trials', else detected)", ge=0, le=2)
    grid: tuple[int, ...] = param((6, 4, 6), "sensors along the box's forward, left, up axes (paper: 3x2x2)",
                                  length=(3, 3), ge=1, le=16)
    hidden: tuple[int, ...] = param((256, 256), "hidden layer widths (paper: one layer, e.g. 64)",
                                    length=(1, 8), ge=1, le=4096)
    epochs: int = param(60, "passes over the training frames", ge=1, le=10_000)
    batch_size: int = param(256, "augmented frames per training step", ge=1, le=65_536)
    learning_rate: float = param(2e-3, "peak learning rate of the one-cycle schedule", gt=0, le=1)
    heading_jitter: float = param(20.0, "augmentation: heading turns up to this many degrees", ge=0, le=180)
    scale_jitter: float = param(0.05, "augmentation: per-axis scaling up to this fraction", ge=0, lt=1)
    noise: float = param(2.0, "augmentation: measurement noise (mm, standard deviation)", ge=0, le=100)
    hide_fraction: float = param(0.2, "augmentation: up to this fraction of markers hidden per frame", ge=0, lt=1)
    ghost_rate: float = param(0.5, "augmentation: ghost points per frame", ge=0, le=10)
    box_quantile: float = param(0.01, "sensor box: the quantile of the points that bounds it", ge=0, lt=0.5)
    seed: int = param(0, "random seed", ge=0, le=2**31 - 1)

    def get_params(self) -> dict[str, Any]:
        """The training parameters, as given."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(TrainingParams)}

    def validate_params(self) -> None:
        """Check every training parameter against its declaration (ParameterError if one is off)."""
        for f in dataclasses.fields(TrainingParams):
            setattr(self, f.name, check(TrainingParams, f.name, getattr(self, f.name)))


@dataclass(kw_only=True, frozen=True)
class LabelOptions:
    """How one capture is labelled: thresholds that any model takes; checked when made."""

    max_acceleration: float = param(300.0, "tracking: the largest acceleration of a marker (m/s^2)", gt=0, le=1e6)
    reach: float = param(300.0, "a label costs most when its point lies this far (mm) from the network's estimate",
                         gt=0, le=1e5)
    reject_cost: float = param(0.8, "a fragment whose cheapest label costs more (0-1) stays unlabelled", gt=0, le=100)
    sure_length: float = param(0.06, "fragments seen this long (s) are labelled from the network first", ge=0, le=60)
    near_reach: float = param(45.0, "like reach, for the rigid donors' predictions (mm)", gt=0, le=1e5)
    min_confidence: float = param(0.0, "fragments labelled with less confidence (0-1) stay unlabelled", ge=0, le=1)
    review_confidence: float = param(0.3, "frames holding a label of less confidence (0-1) are marked doubtful",
                                     ge=0, le=1)
    recheck_confidence: float = param(0.5, "seed labels of less confidence (0-1) are checked by the rigid donors",
                                      ge=0, le=1)
    max_gap: float = param(0.2, "longest gap filled (s)", ge=0, le=60)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check(LabelOptions, f.name, getattr(self, f.name)))


def check(spec: type, name: str, value: Any) -> Any:
    """`value` checked against the declaration of `name` in `spec` and normalised (a tuple as a
    tuple, a float as float); ParameterError names the parameter and the problem."""
    meta, kind = _declarations(spec)[name]
    if isinstance(kind, types.UnionType):  # X | None
        if value is None:
            return None
        kind = typing.get_args(kind)[0]
    if typing.get_origin(kind) is list:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"{name}: expected a list of labels, got {value!r}")
        return list(value)
    if typing.get_origin(kind) is tuple:
        low, high = meta["length"]
        if not isinstance(value, (list, tuple)) or not low <= len(value) <= high:
            count = low if low == high else f"{low}-{high}"
            raise ParameterError(f"{name}: expected {count} integers, got {value!r}")
        return tuple(_number(name, int, item, meta["bounds"]) for item in value)
    return _number(name, kind, value, meta["bounds"])


@functools.cache
def _declarations(spec: type) -> dict[str, tuple[Any, Any]]:
    """Every parameter's metadata and type in `spec`, read once: typing.get_type_hints costs
    0.1 ms a call, and every labelling checks its options."""
    hints = typing.get_type_hints(spec)
    return {f.name: (f.metadata, hints[f.name]) for f in dataclasses.fields(spec)}


BOUNDS = {"ge": (operator.ge, ">="), "gt": (operator.gt, ">"), "le": (operator.le, "<="), "lt": (operator.lt, "<")}


def _number(name: str, kind: type, value: Any, bounds: dict[str, float]) -> Any:
    if isinstance(value, bool) or not isinstance(value, numbers.Real if kind is float else numbers.Integral):
        raise ParameterError(f"{name}: expected {'a number' if kind is float else 'an integer'}, got {value!r}")
    broken = [f"{word} {bounds[k]}" for k, (test, word) in BOUNDS.items() if k in bounds and not test(value, bounds[k])]
    if broken:
        raise ParameterError(f"{name}: must be {' and '.join(broken)}, got {value!r}")
    return kind(value)
