"""Viewpoint jitter: distributions over :class:`~mvbench.sim.cameras.ViewOffset`, presets and held-out sets.

A :class:`Jitter` gives each parameter (azimuth, elevation, distance, roll, fovy) a union of closed
intervals. A sample picks one interval with probability proportional to its length (a point
interval counts as a point mass when all intervals are points) and draws uniformly inside it,
as MV-MWM's camera randomisation does. Environments sample once per episode from their seeded RNG.

Named presets (``mvbench ls jitter`` prints them); every training preset ``P`` has a held-out
``P-heldout`` whose range for every jittered parameter is disjoint from ``P``'s, for evaluation:

=========  ===========  ===========  ============  ===========
preset     azimuth deg  elevation    distance m    roll deg
=========  ===========  ===========  ============  ===========
none       0            0            0             0
small      [-5, 5]      [-1, 1]      [-0.1, 0.1]   [-5, 5]      (MV-MWM's training range)
medium     [-15, 15]    [-5, 5]      [-0.15, 0.15] [-10, 10]
large      [-45, 45]    [-15, 15]    [-0.25, 0.25] [-20, 20]
=========  ===========  ===========  ============  ===========

``embodiment`` emulates another robot's camera instead: mount height ±0.1 m, pitch (elevation) ±5° and
field of view ±5° (held out: height 0.15-0.3 m, pitch and fovy 7.5-12.5° either way), e.g. a low
wheeled base against a legged robot's head for the navigation env's ``ego`` view.

Mounted (wrist) cameras use the same angles with a tenth of the distance range (a wrist camera
that moves 10 cm leaves the gripper).

Explicit ranges are a string ``"azimuth=-10:10,roll=5"`` (``lo:hi`` an interval, a single number a
fixed offset, ``|`` a union: ``"azimuth=-10:-7.5|7.5:10"``) or a dict
``{"azimuth": [-10, 10], "roll": [[-5, -2], [2, 5]]}``. A fixed-offset sweep for a viewpoint-shift
curve is :func:`azimuth_sweep`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mvbench.errors import MvbenchError, unknown
from mvbench.sim.cameras import PARAMS, ViewOffset

Interval = tuple[float, float]

#: Largest offset magnitude of each parameter. Past a full turn an angle repeats itself, past a
#: quarter turn of elevation the camera flips over the pole, and metres past 10 leave the scene
#: (the table is about 1 m across): such a range is a typo or a unit mistake, not an experiment.
#: fovy's range is checked against each view's own fovy when an env is built.
LIMITS = {"azimuth": 360.0, "elevation": 90.0, "distance": 10.0, "roll": 360.0, "fovy": 180.0, "height": 10.0}
_UNITS = {"distance": " m", "height": " m"}


@dataclass(frozen=True)
class Jitter:
    """Per-parameter unions of intervals of offsets; parameters not listed stay at 0."""

    ranges: Mapping[str, tuple[Interval, ...]] = field(default_factory=dict)
    name: str = "custom"

    def __post_init__(self) -> None:
        for param, intervals in self.ranges.items():
            if param not in PARAMS:
                raise unknown("jitter parameter", param, PARAMS)
            for lo, hi in intervals:
                if not (math.isfinite(lo) and math.isfinite(hi)):
                    raise MvbenchError(f"jitter range {param}=[{lo}, {hi}] is not finite")
                if lo > hi:
                    raise MvbenchError(f"jitter range {param}=[{lo}, {hi}] has min > max")
                if max(abs(lo), abs(hi)) > LIMITS[param]:
                    unit = _UNITS.get(param, " deg")
                    raise MvbenchError(
                        f"jitter range {param}=[{lo:g}, {hi:g}] goes beyond +-{LIMITS[param]:g}{unit}; "
                        f"valid {param} offsets lie in [-{LIMITS[param]:g}, {LIMITS[param]:g}]"
                    )

    def sample(self, rng: np.random.Generator) -> ViewOffset:
        """One offset; draws from ``rng`` for every parameter in a fixed order (reproducible)."""
        values = {}
        for param in PARAMS:
            intervals = self.ranges.get(param, ())
            if intervals:
                values[param] = draw_interval(rng, intervals)
        return ViewOffset(**values)

    def contains(self, offset: ViewOffset) -> bool:
        """Whether every jittered parameter of ``offset`` lies in this jitter's ranges."""
        for param, intervals in self.ranges.items():
            x = getattr(offset, param)
            if not any(lo <= x <= hi for lo, hi in intervals):
                return False
        return True

    def overlaps(self, other: Jitter) -> bool:
        """Whether some offset can be drawn from both (a parameter not listed is the point 0)."""
        for param in PARAMS:
            mine, theirs = self.ranges.get(param, ((0.0, 0.0),)), other.ranges.get(param, ((0.0, 0.0),))
            if not any(lo <= b and a <= hi for lo, hi in mine for a, b in theirs):
                return False
        return True

    def to_dict(self) -> dict[str, list[list[float]]]:
        return {p: [[lo, hi] for lo, hi in iv] for p, iv in self.ranges.items()}

    def scaled(self, param: str, factor: float) -> Jitter:
        ranges = dict(self.ranges)
        if param in ranges:
            ranges[param] = tuple((lo * factor, hi * factor) for lo, hi in ranges[param])
        return Jitter(ranges, self.name)

    def shifted(self, azimuth: float) -> Jitter:
        """The same distribution with ``azimuth`` degrees added to every azimuth offset (a swept view)."""
        if azimuth == 0:
            return self
        ranges = dict(self.ranges)
        ranges["azimuth"] = tuple((lo + azimuth, hi + azimuth) for lo, hi in ranges.get("azimuth", ((0.0, 0.0),)))
        return Jitter(ranges, f"{self.name}@{azimuth:+g}")


def draw_interval(rng: np.random.Generator, intervals: Sequence[Interval]) -> float:
    """One number from a union of intervals: an interval picked with probability proportional to its length
    (all equally likely when every one is a point), then uniform inside it (two draws from ``rng``)."""
    lengths = np.array([hi - lo for lo, hi in intervals], dtype=float)
    probs = lengths / lengths.sum() if lengths.sum() > 0 else np.full(len(intervals), 1 / len(intervals))
    k = int(rng.choice(len(intervals), p=probs))
    lo, hi = intervals[k]
    return float(rng.uniform(lo, hi))


def _sym(a: float) -> tuple[Interval, ...]:
    return ((-a, a),)


def _ring(a: float, b: float) -> tuple[Interval, ...]:
    """[-b, -a] U [a, b]: disjoint from [-a', a'] for any a' < a."""
    return ((-b, -a), (a, b))


# name -> (training ranges, held-out ranges); every held-out interval starts beyond the training one
_TABLE: dict[str, tuple[dict[str, tuple[Interval, ...]], dict[str, tuple[Interval, ...]]]] = {
    "none": (
        {},
        {"azimuth": _ring(2.5, 5), "elevation": _ring(0.5, 1), "distance": _ring(0.05, 0.1), "roll": _ring(2.5, 5)},
    ),
    "small": (
        {"azimuth": _sym(5), "elevation": _sym(1), "distance": _sym(0.1), "roll": _sym(5)},
        {
            "azimuth": _ring(7.5, 10),
            "elevation": _ring(1.5, 2.5),
            "distance": _ring(0.12, 0.15),
            "roll": _ring(7.5, 10),
        },
    ),
    "medium": (
        {"azimuth": _sym(15), "elevation": _sym(5), "distance": _sym(0.15), "roll": _sym(10)},
        {"azimuth": _ring(20, 30), "elevation": _ring(7, 10), "distance": _ring(0.18, 0.25), "roll": _ring(15, 20)},
    ),
    "large": (
        {"azimuth": _sym(45), "elevation": _sym(15), "distance": _sym(0.25), "roll": _sym(20)},
        {"azimuth": _ring(55, 75), "elevation": _ring(18, 25), "distance": _ring(0.3, 0.35), "roll": _ring(25, 30)},
    ),    # another robot's camera rather than another place in the room: mount height, pitch and lens
    "embodiment": (
        {"height": _sym(0.1), "elevation": _sym(5), "fovy": _sym(5)},
        {"height": _ring(0.15, 0.3), "elevation": _ring(7.5, 12.5), "fovy": _ring(7.5, 12.5)},
    ),
}

#: All preset names: the training presets and their held-out partners.
PRESETS: dict[str, Jitter] = {}
for _name, (_train, _held) in _TABLE.items():
    PRESETS[_name] = Jitter(_train, _name)
    PRESETS[f"{_name}-heldout"] = Jitter(_held, f"{_name}-heldout")
TRAIN_PRESETS = tuple(_TABLE)

#: Mounted cameras keep the angles and scale distance offsets by this factor.
MOUNT_DISTANCE_SCALE = 0.1


def heldout_of(name: str) -> str:
    """The held-out partner of a training preset."""
    if name not in _TABLE:
        raise unknown("training jitter preset", name, _TABLE)
    return f"{name}-heldout"


def _parse_number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MvbenchError(f"jitter {where}: {text!r} is not a number") from None


def _parse_string(spec: str) -> Jitter:
    ranges: dict[str, tuple[Interval, ...]] = {}
    for part in spec.split(","):
        if "=" not in part:
            raise MvbenchError(
                f"jitter {part!r} is neither a preset nor param=lo:hi; presets: {', '.join(PRESETS)}; "
                f"params: {', '.join(PARAMS)}"
            )
        param, _, body = part.partition("=")
        param = param.strip()
        intervals = []
        for piece in body.split("|"):
            lo_s, sep, hi_s = piece.partition(":")
            lo = _parse_number(lo_s.strip(), param)
            hi = _parse_number(hi_s.strip(), param) if sep else lo
            intervals.append((lo, hi))
        ranges[param] = tuple(intervals)
    return Jitter(ranges, spec)


def _parse_mapping(spec: Mapping[str, Any]) -> Jitter:
    ranges: dict[str, tuple[Interval, ...]] = {}
    for param, value in spec.items():
        if param not in PARAMS:
            raise unknown("jitter parameter", param, PARAMS)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):  # e.g. "abc", or ragged lists
            raise MvbenchError(
                f"jitter range for {param!r} must be a number, [lo, hi] or [[lo, hi], ...]; got {value!r}"
            ) from None
        if arr.ndim == 0:
            arr = np.array([[arr, arr]])
        elif arr.ndim == 1 and arr.shape == (2,):
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise MvbenchError(
                f"jitter range for {param!r} must be a number, [lo, hi] or [[lo, hi], ...]; got {value!r}"
            )
        ranges[param] = tuple((float(lo), float(hi)) for lo, hi in arr)
    return Jitter(ranges)


def parse_jitter(spec: str | Mapping[str, Any] | Jitter | None) -> Jitter:
    """A :class:`Jitter` from a preset name, a ``param=lo:hi`` string, a dict of ranges, or None."""
    if spec is None:
        return PRESETS["none"]
    if isinstance(spec, Jitter):
        return spec
    if isinstance(spec, str):
        name = spec.strip()
        if name in PRESETS:
            return PRESETS[name]
        if "=" not in name:
            raise unknown("jitter preset", name, PRESETS)
        return _parse_string(name)
    if isinstance(spec, Mapping):
        return _parse_mapping(spec)
    raise MvbenchError(f"jitter must be a preset name, a 'param=lo:hi' string or a dict; got {spec!r}")


def for_view_kind(jitter: Jitter, kind: str) -> Jitter:
    """The jitter a view of ``kind`` actually gets (presets scale distance for mounted views)."""
    if kind == "mount" and jitter.name.split("@")[0] in PRESETS:  # presets, also when shifted
        return jitter.scaled("distance", MOUNT_DISTANCE_SCALE)
    return jitter


def azimuth_sweep(offsets: Sequence[float] = (0, 15, 30, 45, 60, 90)) -> list[Jitter]:
    """Fixed azimuth offsets from the nominal view, for a viewpoint-shift curve."""
    return [Jitter({"azimuth": ((float(a), float(a)),)}, f"azimuth={a:g}") for a in offsets]


@dataclass
class Shake:
    """Per-step random walk of a mounted camera's angles, pulled back towards 0 so it stays small.

    ``x <- (1 - pull) * x + N(0, std)`` for azimuth, elevation and roll, in degrees.
    """

    std: float = 0.0
    pull: float = 0.1
    state: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def reset(self) -> None:
        self.state = np.zeros(3)

    def step(self, rng: np.random.Generator) -> ViewOffset:
        if self.std > 0:
            self.state = (1 - self.pull) * self.state + rng.normal(0.0, self.std, size=3)
        az, el, roll = self.state
        return ViewOffset(azimuth=float(az), elevation=float(el), roll=float(roll))
