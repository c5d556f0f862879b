"""Topic streams of one recording, brought onto one clock.

A dVRK recording is several streams (``measured_cp``, ``setpoint_cp``,
``measured_js`` …), each with its own time stamps. :func:`merge_streams` picks
one as the clock (or a regular ``rate_hz`` grid) and interpolates the others onto
it: linearly for values, by slerp for quaternions, and null where the nearest
source sample is farther than a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from surgcli.errors import DataError, UsageError
from surgcli.kinematics import TimebaseReport, clean_timebase, interp_linear, make_continuous, slerp


@dataclass
class Stream:
    """One topic of one arm.

    Attributes
    ----------
    arm : str
        Lower-case arm name (``psm1``).
    topic : str
        CRTK topic name without the arm (``measured_cp``, ``jaw/measured_js``).
    stamps_ns : ndarray of int64, shape (n,)
        Time stamps, ns.
    columns : dict of str to ndarray, shape (n,)
        Schema columns *with* the arm prefix (``psm1_x``, ``psm1_qw``, ``psm1_j0``).
    quaternions : list of tuple of 4 str
        Groups of columns that form a quaternion ``(qx, qy, qz, qw)``.
    """

    arm: str
    topic: str
    stamps_ns: NDArray[np.int64]
    columns: dict[str, NDArray[np.float64]]
    quaternions: list[tuple[str, str, str, str]] = field(default_factory=list)

    @property
    def name(self) -> str:
        return f"{self.arm}/{self.topic}"


@dataclass
class MergeReport:
    """What :func:`merge_streams` did."""

    clock: str
    n_repeated: int = 0
    n_backwards: int = 0
    n_samples_in: int = 0
    nulls: dict[str, int] = field(default_factory=dict)

    def timebase_note(self, source: object) -> str | None:
        if not (self.n_repeated or self.n_backwards):
            return None
        return (f"{source}: {self.n_repeated} repeated and {self.n_backwards} backwards time stamps out of "
                f"{self.n_samples_in}; sorted and kept the last sample of equal stamps")


def _clean(stream: Stream) -> tuple[Stream, TimebaseReport]:
    idx, rep = clean_timebase(stream.stamps_ns)
    cols = {k: np.asarray(v, dtype=float)[idx] for k, v in stream.columns.items()}
    for group in stream.quaternions:
        q = make_continuous(np.column_stack([cols[c] for c in group]))
        for k, c in enumerate(group):
            cols[c] = q[:, k]
    return Stream(stream.arm, stream.topic, np.asarray(stream.stamps_ns)[idx], cols, stream.quaternions), rep


def pick_clock(streams: list[Stream], clock: str | None) -> Stream:
    """The clock stream: ``clock`` (``topic`` or ``arm/topic``), else the first ``measured_cp``."""
    if clock is not None:
        c = clock.strip("/").lower()
        matches = [s for s in streams if s.name == c or s.topic == c]
        if not matches:
            raise UsageError(f"--clock: no stream {clock!r}; found {', '.join(s.name for s in streams)}")
        return matches[0]
    for topic in ("measured_cp", "setpoint_cp", "measured_js"):
        for s in streams:
            if s.topic == topic:
                return s
    return streams[0]


def merge_streams(streams: list[Stream], clock: str | None = None, rate_hz: float | None = None,
                  tolerance_s: float | None = None) -> tuple[NDArray[np.int64], dict[str, NDArray[np.float64]],
                                                           MergeReport]:
    """Bring streams onto one clock.

    Parameters
    ----------
    streams : list of Stream
    clock : str, optional
        Stream to use as the clock (``measured_cp`` or ``psm1/measured_js``).
    rate_hz : float, optional
        Resample everything onto a regular clock at this rate instead, spanning
        the clock stream's first to last stamp.
    tolerance_s : float, optional
        A value is null where the nearest sample of its stream is farther than
        this. Default: twice the stream's median sampling period.

    Returns
    -------
    stamps_ns : ndarray of int64, shape (m,)
        Strictly increasing.
    columns : dict of str to ndarray, shape (m,)
    report : MergeReport
    """
    if not streams:
        raise DataError("no streams to merge")
    cleaned = []
    rep = MergeReport(clock="")
    for s in streams:
        if len(s.stamps_ns) == 0:
            continue
        c, r = _clean(s)
        cleaned.append(c)
        rep.n_repeated += r.n_repeated
        rep.n_backwards += r.n_backwards
        rep.n_samples_in += r.n_in
    if not cleaned:
        raise DataError("every stream is empty")
    base = pick_clock(cleaned, clock)
    if rate_hz is not None:
        if not rate_hz > 0:
            raise UsageError(f"--rate: expected a positive rate in Hz, got {rate_hz}")
        step = 1e9 / rate_hz
        n = int(np.floor((base.stamps_ns[-1] - base.stamps_ns[0]) / step)) + 1
        stamps = base.stamps_ns[0] + np.round(np.arange(n) * step).astype(np.int64)
        rep.clock = f"regular {rate_hz:g} Hz over {base.name}"
    else:
        stamps = base.stamps_ns
        rep.clock = base.name
    out: dict[str, NDArray[np.float64]] = {}
    t_dst = (stamps - stamps[0]).astype(float) * 1e-9
    for s in cleaned:
        if s is base and rate_hz is None:
            out.update(s.columns)
            continue
        t_src = (s.stamps_ns - stamps[0]).astype(float) * 1e-9
        period = float(np.median(np.diff(t_src))) if len(t_src) > 1 else 0.0
        tol = tolerance_s if tolerance_s is not None else max(2.0 * period, 1e-3)
        j = np.clip(np.searchsorted(t_src, t_dst), 1, max(len(t_src) - 1, 1))
        near = np.minimum(np.abs(t_dst - t_src[j - 1]), np.abs(t_src[np.minimum(j, len(t_src) - 1)] - t_dst))
        inside = (t_dst >= t_src[0] - tol) & (t_dst <= t_src[-1] + tol)
        ok = inside & (near <= tol)
        quat_cols = {c for g in s.quaternions for c in g}
        plain = [c for c in s.columns if c not in quat_cols]
        if plain:
            src = np.column_stack([s.columns[c] for c in plain])
            vals = interp_linear(t_src, src, np.clip(t_dst, t_src[0], t_src[-1]))
            for k, c in enumerate(plain):
                v = vals[:, k]
                v[~ok] = np.nan
                out[c] = v
        for g in s.quaternions:
            q = slerp(t_src, np.column_stack([s.columns[c] for c in g]), np.clip(t_dst, t_src[0], t_src[-1]))
            q[~ok] = np.nan
            for k, c in enumerate(g):
                out[c] = q[:, k]
        n_null = int(np.count_nonzero(~ok))
        if n_null:
            rep.nulls[s.name] = n_null
    return stamps, out, rep
