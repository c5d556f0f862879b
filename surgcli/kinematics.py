"""Rotations, quaternions and time bases for kinematic streams.

Quaternions are ``(qx, qy, qz, qw)``, scalar last, as in SciPy. Conversion names
follow ``x_from_y``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _check_shape(name: str, a: NDArray[np.generic], tail: tuple[int, ...]) -> None:
    if a.ndim != len(tail) + 1 or a.shape[1:] != tail:
        want = ", ".join(["n", *map(str, tail)])
        raise ValueError(f"{name}: expected shape ({want}), got {a.shape}")


def nearest_rotation(matrices: FloatArray) -> FloatArray:
    """Project matrices onto the nearest rotation (Frobenius norm).

    Uses Newton's polar iteration ``R <- (R + R^-T) / 2`` (with the inverse
    transpose from cofactors), which converges quadratically for matrices near a
    rotation, as measured kinematics are; matrices it does not settle within a
    few steps (far from a rotation, or a reflection) go through the SVD.

    Parameters
    ----------
    matrices : ndarray, shape (n, 3, 3)

    Returns
    -------
    ndarray, shape (n, 3, 3)
        Proper rotations (det = +1).
    """
    m = np.asarray(matrices, dtype=float)
    _check_shape("matrices", m, (3, 3))
    r = m.copy()
    for _ in range(6):
        cof = np.stack([np.cross(r[:, 1], r[:, 2]), np.cross(r[:, 2], r[:, 0]), np.cross(r[:, 0], r[:, 1])], axis=1)
        det = np.einsum("ij,ij->i", r[:, 0], cof[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            nxt = 0.5 * (r + cof / det[:, None, None])
        step = np.abs(nxt - r).max(axis=(1, 2))
        r = nxt
        if np.all(step < 1e-15):
            break
    bad = ~(np.isfinite(r).all(axis=(1, 2)))
    err = np.abs(r @ r.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    bad |= ~(err < 1e-12) | (np.linalg.det(r) <= 0)
    if bad.any():
        u, _, vt = np.linalg.svd(m[bad])
        d = np.sign(np.linalg.det(u @ vt))
        d[d == 0] = 1.0
        u[:, :, 2] *= d[:, None]
        r[bad] = u @ vt
    return r


def quat_from_matrix(matrices: FloatArray) -> FloatArray:
    """Unit quaternions ``(qx, qy, qz, qw)`` of rotation matrices.

    The matrices are first projected onto the nearest rotation, so slightly
    non-orthonormal inputs (JIGSAWS MTMs are orthonormal to about 1e-3) give
    the rotation closest to them. Signs are made continuous along the rows.

    Parameters
    ----------
    matrices : ndarray, shape (n, 3, 3)

    Returns
    -------
    ndarray, shape (n, 4)
    """
    from scipy.spatial.transform import Rotation

    r = nearest_rotation(matrices)
    return make_continuous(Rotation.from_matrix(r).as_quat())


def matrix_from_quat(quats: FloatArray) -> FloatArray:
    """Rotation matrices of quaternions ``(qx, qy, qz, qw)``, shape (n, 4) -> (n, 3, 3)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quats, dtype=float)
    _check_shape("quats", q, (4,))
    return Rotation.from_quat(q).as_matrix()


def quat_from_rotvec(rotvecs: FloatArray) -> FloatArray:
    """Quaternions of axis-angle rotation vectors (radians), shape (n, 3) -> (n, 4), continuous."""
    from scipy.spatial.transform import Rotation

    v = np.asarray(rotvecs, dtype=float)
    _check_shape("rotvecs", v, (3,))
    return make_continuous(Rotation.from_rotvec(v).as_quat())


def normalize_quat(quats: FloatArray) -> FloatArray:
    """Unit-normalise quaternions, shape (n, 4); NaN rows stay NaN."""
    q = np.asarray(quats, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def make_continuous(quats: FloatArray) -> FloatArray:
    """Flip quaternion signs so consecutive rows have a non-negative dot product.

    ``q`` and ``-q`` are the same rotation; continuity makes interpolation and
    differentiation along time meaningful. Rows with NaN are skipped over.

    Parameters
    ----------
    quats : ndarray, shape (n, 4)

    Returns
    -------
    ndarray, shape (n, 4)
    """
    q = np.array(quats, dtype=float, copy=True)
    _check_shape("quats", q, (4,))
    ok = np.flatnonzero(np.isfinite(q).all(axis=1))
    if ok.size < 2:
        return q
    v = q[ok]
    dots = np.einsum("ij,ij->i", v[1:], v[:-1])
    flips = np.concatenate([[False], dots < 0])
    sign = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    q[ok] = v * sign[:, None]
    return q


def slerp(t_src: FloatArray, quats: FloatArray, t_dst: FloatArray) -> FloatArray:
    """Spherical linear interpolation of a quaternion stream at new times.

    Parameters
    ----------
    t_src : ndarray, shape (n,), s, strictly increasing
    quats : ndarray, shape (n, 4)
    t_dst : ndarray, shape (m,), s, within ``[t_src[0], t_src[-1]]``

    Returns
    -------
    ndarray, shape (m, 4)
        Sign-continuous with ``quats``.
    """
    q = make_continuous(normalize_quat(quats))
    t_src = np.asarray(t_src, dtype=float)
    t_dst = np.asarray(t_dst, dtype=float)
    if len(t_src) == 1:
        return np.repeat(q, len(t_dst), axis=0)
    i = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    h = (t_dst - t_src[i]) / (t_src[i + 1] - t_src[i])
    h = np.clip(h, 0.0, 1.0)[:, None]
    q0, q1 = q[i], q[i + 1]
    dot = np.clip(np.einsum("ij,ij->i", q0, q1), -1.0, 1.0)[:, None]
    theta = np.arccos(dot)
    s = np.sin(theta)
    small = s < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(small, 1.0 - h, np.sin((1.0 - h) * theta) / s)
        b = np.where(small, h, np.sin(h * theta) / s)
    out = a * q0 + b * q1
    return normalize_quat(out)


@dataclass(frozen=True)
class TimebaseReport:
    """What :func:`clean_timebase` did: counts of repeated and backwards stamps."""

    n_in: int
    n_repeated: int
    n_backwards: int

    @property
    def changed(self) -> bool:
        return self.n_repeated > 0 or self.n_backwards > 0

    def describe(self, source: object) -> str:
        return (f"{source}: {self.n_repeated} repeated and {self.n_backwards} backwards time stamps "
                f"out of {self.n_in}; sorted and kept the last sample of equal stamps")


def clean_timebase(stamps: NDArray[np.generic]) -> tuple[NDArray[np.intp], TimebaseReport]:
    """Order samples by time, keeping the last of equal stamps (stable).

    Parameters
    ----------
    stamps : ndarray, shape (n,)
        Time stamps (any numeric unit), in recording order.

    Returns
    -------
    index : ndarray of int, shape (m,)
        Rows to keep, in strictly increasing stamp order.
    report : TimebaseReport
        How many stamps were repeated (equal to an earlier one) and how many
        went backwards (smaller than their predecessor).
    """
    s = np.asarray(stamps)
    n = len(s)
    if n == 0:
        return np.zeros(0, dtype=np.intp), TimebaseReport(0, 0, 0)
    backwards = int(np.count_nonzero(np.diff(s) < 0))
    order = np.argsort(s, kind="stable")
    ss = s[order]
    keep_last = np.ones(n, dtype=bool)
    keep_last[:-1] = ss[1:] != ss[:-1]
    idx = order[keep_last]
    return idx.astype(np.intp), TimebaseReport(n, n - len(idx), backwards)


def interp_linear(t_src: FloatArray, values: FloatArray, t_dst: FloatArray) -> FloatArray:
    """Linear interpolation of each column of ``values`` at ``t_dst``.

    Parameters
    ----------
    t_src : ndarray, shape (n,), strictly increasing
    values : ndarray, shape (n, k)
    t_dst : ndarray, shape (m,)

    Returns
    -------
    ndarray, shape (m, k)
    """
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    t_src = np.asarray(t_src, dtype=float)
    t_dst = np.asarray(t_dst, dtype=float)
    if len(t_src) == 1:
        return np.repeat(v, len(t_dst), axis=0)
    i = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 2)
    h = ((t_dst - t_src[i]) / (t_src[i + 1] - t_src[i]))[:, None]
    return v[i] * (1.0 - h) + v[i + 1] * h
