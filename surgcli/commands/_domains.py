"""The domain of every numeric option of every command, checked in one place.

Each numeric option has a stated range (:data:`DOMAINS`, by parameter name, with
per-command exceptions in :data:`BY_COMMAND`); :func:`check_options` runs before
the command does any work (from :func:`surgcli.commands._common.handle_errors`)
and refuses NaN, infinities, negative and absurd values with exit 2 and one line:
``--smoothing: expected a number in (0, 60] s, got nan``. A test checks that every
int or float option of every command has a domain here.

The ranges are the ones that make physical sense for the option; what a value
costs in memory (samples of a rollout, rows of a resampled table) is bounded
separately, against the input, by :mod:`surgcli.limits`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from surgcli.errors import UsageError


@dataclass(frozen=True)
class Domain:
    """A closed or half-open interval ``[lo, hi]`` (``lo_open``: ``(lo, hi]``) with a unit."""

    lo: float
    hi: float
    lo_open: bool = False
    unit: str = ""
    integer: bool = False

    noun: str = ""

    def describe(self) -> str:
        """``a positive number up to 60 s``, ``an integer in [0, 256]``."""
        kind = self.noun or ("integer" if self.integer else "number")
        lo, hi = _num(self.lo), _num(self.hi)
        unit = f" {self.unit}" if self.unit else ""
        if self.lo == 0 and self.lo_open or self.lo == 1 and self.integer and not self.lo_open:
            return f"a positive {kind} up to {hi}{unit}"
        if self.lo == 0:
            return f"a non-negative {kind} up to {hi}{unit}"
        article = "an" if kind[0] in "aeiou" else "a"
        return f"{article} {kind} in {'(' if self.lo_open else '['}{lo}, {hi}]{unit}"

    def contains(self, value: float) -> bool:
        if isinstance(value, float) and not math.isfinite(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        return bool(above and value <= self.hi)


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e12 else f"{v:.6g}"


def _pos(hi: float, unit: str = "", noun: str = "") -> Domain:
    return Domain(0.0, hi, lo_open=True, unit=unit, noun=noun)


def _nonneg(hi: float, unit: str = "") -> Domain:
    return Domain(0.0, hi, unit=unit)


def _int(lo: int, hi: int, unit: str = "") -> Domain:
    return Domain(lo, hi, unit=unit, integer=True)


_ANY = Domain(-1e6, 1e6)  # a finite value whose sign means something (a gripper level, a threshold)

#: Parameter name -> its domain, for every command that has the parameter.
DOMAINS: dict[str, Domain] = {
    "jobs": _int(0, 1024),
    "rate": _pos(100_000.0, "Hz", "rate"),
    "n_basis": _int(1, 2000),
    "dt": _pos(3600.0, "s"),
    "duration": _pos(86_400.0, "s"),
    "max_samples": _int(1, 10**10, "samples"),
    "fps": _pos(1000.0, "Hz", "rate"),
    "keyframe_interval": _int(1, 10_000, "frames"),
    # segment --method motion
    "smoothing": _pos(60.0, "s"),
    "window": _pos(600.0, "s"),
    "velocity_scale": _pos(10.0, "m/s"),
    "jaw_scale": _pos(10.0, "rad"),
    "threshold": _nonneg(1000.0),
    "gripper_bonus": _nonneg(1000.0),
    "min_duration": _nonneg(86_400.0, "s"),
    "jaw_closed": Domain(-2 * math.pi, 2 * math.pi, unit="rad"),
    "jaw_open": Domain(-2 * math.pi, 2 * math.pi, unit="rad"),
    "hold_speed": _nonneg(10.0, "m/s"),
    # segment --method phases
    "eps_gap": _ANY,
    "eps_open": _ANY,
    "hold_frames": _int(1, 100_000, "frames"),
    # score-cut, plot score-cut
    "diameter": _pos(10.0, "m"),
    "tolerance": _nonneg(1.0, "m"),
    "scale": _pos(1.0, "m/px"),
    "dpi": _int(1, 1000),
    # stereo
    "square": _pos(10.0, "m"),
    "max_pair_error": _pos(1000.0, "px"),
    "epipolar_tol": _pos(10_000.0, "px"),
    "min_area": Domain(1.0, 1e8, unit="px²"),
    # eval
    "rho_low": _nonneg(100.0, "%"),
    "rho_high": _nonneg(100.0, "%"),
    "confidence": Domain(0.0, 1.0, lo_open=True),
    "max_gap": _pos(1e6, "s"),
    "gap": _ANY,
    "open_": _ANY,
    # train-segmenter, crossval
    "fold": _int(1, 100_000),
    "epochs": _int(1, 100_000),
    "rate_hz": _pos(1000.0, "Hz", "rate"),
    "channels": _int(1, 1024),
    "class_weight": Domain(0.0, 2.0),
    "members": _int(1, 16),
    "seed": _int(0, 2**31 - 1),
}

#: (command function, parameter) -> a domain differing from :data:`DOMAINS`.
BY_COMMAND: dict[tuple[str, str], Domain] = {
    ("eval_segments_cli", "tolerance"): Domain(0, 1_000_000, integer=True, noun="number of frames"),
    ("triangulate_cli", "rate"): _pos(10_000.0, "Hz", "rate"),
    ("triangulate_cli", "jobs"): _int(0, 256),
}


def domain_of(command: str, param: str) -> Domain | None:
    """The domain of ``param`` of the command function ``command`` (``segment_cli``), if it has one."""
    return BY_COMMAND.get((command, param)) or DOMAINS.get(param)


def check_options(command: str, values: Mapping[str, Any]) -> None:
    """Refuse the first numeric option of ``values`` outside its domain (:class:`UsageError`, exit 2).

    Parameters
    ----------
    command : str
        The command function's name (``segment_cli``).
    values : mapping of str to object
        The parsed options; ``None`` (not given) and non-numbers are skipped.
    """
    for name, value in values.items():
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        dom = domain_of(command, name)
        if dom is None or dom.contains(value):
            continue
        flag = "--" + name.rstrip("_").replace("_", "-")
        got = f"{value:g}" if isinstance(value, float) else str(value)
        raise UsageError(f"{flag}: expected {dom.describe()}, got {got}")


def domains_markdown() -> str:
    """The table of :data:`DOMAINS` and :data:`BY_COMMAND` as docs/errors.md shows it."""
    rows = ["| option | domain |", "| --- | --- |"]
    for name, dom in sorted(DOMAINS.items()):
        rows.append(f"| `--{name.rstrip('_').replace('_', '-')}` | {dom.describe()} |")
    for (cmd, name), dom in sorted(BY_COMMAND.items()):
        command = cmd.removesuffix("_cli").replace("_", " ").replace("eval segments", "eval segments")
        rows.append(f"| `surg {command} --{name.replace('_', '-')}` | {dom.describe()} |")
    return "\n".join(rows) + "\n"
