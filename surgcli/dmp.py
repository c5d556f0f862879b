"""Dynamic Movement Primitives: position, orientation and gripper on one phase.

The numeric core of ``surg learn-dmp`` and ``surg rollout`` (seed paper 001,
§2-§4). Everything is written in *normalised time* ``s = t / tau`` in [0, 1],
so a DMP learned from a segment of ``N`` uniform samples depends on ``N`` only
through its design matrix, and all segments of one length share it.

Formulation
-----------
phase
    ``x(s) = exp(-alpha_x s)`` with ``alpha_x = ln 100`` (x(1) = 0.01).
position and gripper (``z = y - g``, ``' = d/ds``)
    ``z'' = -alpha beta z - alpha z' + f(s)``, i.e. ``tau^2 y'' = alpha(beta(g - y) - tau y') + f``,
    alpha = 25, beta = 6.25 (critically damped).
orientation (Ude et al. 2014)
    ``eta' = alpha(beta e - eta) + f_o(s)``, ``q' = 1/2 eta * q`` with the
    shortest-path error ``e = 2 log(g * conj(q))`` and ``eta = tau omega``
    (world-frame angular velocity times tau).
forcing term
    ``f(s) = x(s) sum_i w_i psi_i(s) / sum_i psi_i(s)``: ``n`` Gaussians evenly
    spaced in time, neighbours crossing at 0.5, and **no** per-axis ``(g - y0)``
    scaling (it blows up along axes a demonstration barely moves on).
fit
    Batched joint least squares, one pseudo-inverse per segment length: the
    reproduction residual of the rollout from rest (through the same exact
    discretisation; for orientation in the linearised exponential coordinates,
    with the demonstration's nonlinear term as a known input) stacked over the
    forcing-term residual (forcing term from second-order finite differences,
    weighted by ``FIT_MU / (alpha beta)``). The first term makes actions that
    start moving (real gestures are cut mid-motion) reproduce from rest; the
    second keeps the weights regular.
rollout
    Position and gripper: exact discretisation of the linear system with the
    forcing term held first-order (linear) between samples. Orientation: RK4 in
    the exponential coordinates of the goal error, ``e' = -J_r(e)^-1 eta``
    (an exact rewrite of Ude's equations on SO(3), re-wrapped to |e| <= pi
    every step), batched over actions.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from surgcli.errors import DataError, UsageError
from surgcli.schema import DEMOS_PER_CHUNK

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from surgcli.library import ActionDescriptor, Library

log = logging.getLogger("surgcli")

FloatArray = NDArray[np.float64]

ALPHA = 25.0
"""Damping gain alpha of the transformation systems."""
BETA = 6.25
"""Spring gain beta (alpha / 4: critically damped)."""
ALPHA_X = math.log(100.0)
"""Phase decay: x(tau) = 0.01."""
OVERLAP = 0.5
"""Value at which neighbouring basis functions cross."""
N_BASIS = 50
MIN_SAMPLES = 5
BATCH_SEGMENTS = 128
"""learn-dmp fits at most this many segments of one length as one batch."""
PENDING_SAMPLES = 1_000_000
"""learn-dmp keeps at most about this many segment samples (~72 B each) waiting for a full batch."""
"""Shortest segment that is fitted (finite differences need 4 samples)."""
SIMILARITY_MIN_RATIO = 0.1
"""Below this |g - y0| / (largest distance of the demo from y0) a new goal is a translation."""


def constants() -> dict[str, Any]:
    """The DMP constants and conventions, as stored in a library's ``dmp`` field."""
    return {
        "alpha": ALPHA,
        "beta": BETA,
        "alpha_x": ALPHA_X,
        "overlap": OVERLAP,
        "phase": "x = exp(-alpha_x t / tau)",
        "basis": "normalised Gaussians evenly spaced in time",
        "forcing": "x * sum(w psi) / sum(psi), no (g - y0) scaling",
        "orientation": "Ude et al. 2014 unit quaternion, e = 2 log(g * conj(q)) shortest path",
        "integrator": "exact first-order-hold (position, gripper); RK4 on exponential coordinates (orientation)",
        "fit": "joint least squares: rollout-from-rest residual + forcing residual * mu / (alpha beta)",
        "fit_mu": FIT_MU,
        "goal_map": "similarity (rotation and uniform scale of start->goal)",
        "similarity_min_ratio": SIMILARITY_MIN_RATIO,
        "units": {"position": "m", "orientation": "quaternion qx qy qz qw", "gripper": "rad", "tau": "s"},
    }


@dataclass(frozen=True)
class Gains:
    """The numeric constants a rollout needs (taken from a library's ``dmp``)."""

    alpha: float = ALPHA
    beta: float = BETA
    alpha_x: float = ALPHA_X
    overlap: float = OVERLAP

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> Gains:
        if not d:
            return cls()
        return cls(float(d.get("alpha", ALPHA)), float(d.get("beta", BETA)),
                   float(d.get("alpha_x", ALPHA_X)), float(d.get("overlap", OVERLAP)))


# --- phase and basis ------------------------------------------------------------

def phase(s: FloatArray, alpha_x: float = ALPHA_X) -> FloatArray:
    """Phase ``x = exp(-alpha_x s)`` of normalised times ``s`` (shape (m,), 0..1)."""
    return np.exp(-alpha_x * np.asarray(s, dtype=float))


def basis(s: FloatArray, n_basis: int = N_BASIS, alpha_x: float = ALPHA_X,
          overlap: float = OVERLAP) -> FloatArray:
    """Forcing-term design matrix ``x(s) psi_i(s) / sum_j psi_j(s)``.

    Parameters
    ----------
    s : ndarray, shape (m,)
        Normalised times ``t / tau`` in [0, 1].
    n_basis : int
        Number of Gaussians; centres evenly spaced in ``s`` on [0, 1], widths
        such that neighbours cross at ``overlap``.

    Returns
    -------
    ndarray, shape (m, n_basis)
    """
    s = np.asarray(s, dtype=float)
    if n_basis < 1:
        raise UsageError(f"--n-basis: expected at least 1, got {n_basis}")
    if n_basis == 1:
        psi = np.ones((len(s), 1))
    else:
        c = np.linspace(0.0, 1.0, n_basis)
        width = -4.0 * math.log(overlap) * (n_basis - 1) ** 2
        d = s[:, None] - c[None, :]
        # subtract the nearest centre's exponent: same ratio, no underflow
        logp = -width * d * d
        psi = np.exp(logp - logp.max(axis=1, keepdims=True))
    return phase(s, alpha_x)[:, None] * psi / psi.sum(axis=1, keepdims=True)


FIT_MU = 0.01
"""Weight of the forcing-term residual (divided by alpha beta, so in metres or radians)
against the reproduction residual in the joint least-squares fit."""

_DESIGN: dict[tuple[int, int, float, float, float, float, float], tuple[FloatArray, FloatArray]] = {}


def _responses(n_samples: int, u: FloatArray, gains: Gains) -> tuple[FloatArray, FloatArray]:
    """Responses from rest of the linear system to inputs ``u (N, m)`` and its free response from ``z0 = 1``.

    Uses the same exact first-order-hold discretisation as :func:`rollout_batch`.
    Returns ``B (N, m)`` and ``phi (N,)``.
    """
    k_steps = n_samples - 1
    h = 1.0 / k_steps
    phi, g0, g1 = _foh(h, gains)
    m = u.shape[1]
    z = np.zeros(m + 1)
    v = np.zeros(m + 1)
    z[m] = 1.0
    uu = np.concatenate([u, np.zeros((n_samples, 1))], axis=1)
    du = np.diff(uu, axis=0) / h
    out = np.empty((n_samples, m + 1))
    out[0] = z
    for k in range(k_steps):
        z, v = (phi[0, 0] * z + phi[0, 1] * v + g0[0] * uu[k] + g1[0] * du[k],
                phi[1, 0] * z + phi[1, 1] * v + g0[1] * uu[k] + g1[1] * du[k])
        out[k + 1] = z
    return out[:, :m], out[:, m]


def _design(n_samples: int, n_basis: int, gains: Gains, mu: float) -> tuple[FloatArray, FloatArray]:
    """Pseudo-inverse ``P (n_basis, 2N)`` of the joint design matrix of one segment length, and ``phi (N,)``.

    The rows are ``[B; (mu / alpha beta) A]``: the response of the rollout from
    rest to each basis function (reproduction residual, m or rad) over the
    forcing-term design matrix ``A`` (forcing residual scaled to m or rad).
    """
    key = (n_samples, n_basis, gains.alpha, gains.beta, gains.alpha_x, gains.overlap, mu)
    got = _DESIGN.get(key)
    if got is None:
        a = basis(np.linspace(0.0, 1.0, n_samples), n_basis, gains.alpha_x, gains.overlap)
        b, phi = _responses(n_samples, a, gains)
        got = (np.linalg.pinv(np.vstack([b, (mu / (gains.alpha * gains.beta)) * a])), phi)
        if len(_DESIGN) > 256:
            _DESIGN.clear()
        _DESIGN[key] = got
    return got


# --- quaternions (batched, scalar last) -------------------------------------------

def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a * b`` of quaternions ``(..., 4)`` (qx qy qz qw), broadcasting."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_conj(q: FloatArray) -> FloatArray:
    """Conjugate (inverse of a unit quaternion), shape (..., 4)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def rotvec_from_quat(q: FloatArray) -> FloatArray:
    """Rotation vectors (radians) of unit quaternions, shortest path: ``2 log(q)``, (..., 4) -> (..., 3)."""
    q = np.where(q[..., 3:4] < 0.0, -q, q)
    v = q[..., :3]
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    w = q[..., 3]
    angle = 2.0 * np.arctan2(n, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(n > 1e-12, angle / np.where(n > 1e-12, n, 1.0), 2.0 / np.maximum(w, 1e-300))
    return v * k[..., None]


def quat_from_rotvec(r: FloatArray) -> FloatArray:
    """Unit quaternions of rotation vectors (radians): ``exp(r / 2)``, (..., 3) -> (..., 4)."""
    th = np.sqrt(np.einsum("...i,...i->...", r, r))
    half = 0.5 * th
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(th > 1e-8, np.sin(half) / np.where(th > 1e-8, th, 1.0), 0.5 - th * th / 48.0)
    return np.concatenate([r * k[..., None], np.cos(half)[..., None]], axis=-1)


def quat_rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def matrix_from_quat(q: FloatArray) -> FloatArray:
    """Rotation matrices of unit quaternions, (..., 4) -> (..., 3, 3)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def continuous_quats(q: FloatArray) -> FloatArray:
    """Sign-continuous quaternions along axis -2 with a canonical first sign.

    Consecutive samples get a non-negative dot product (``q`` and ``-q`` are the
    same rotation) and the first sample gets ``qw > 0`` (ties broken by qx, qy,
    qz), so a sign-flipped copy of a stream gives bit-identical output.

    Parameters
    ----------
    q : ndarray, shape (..., n, 4)
    """
    q = np.asarray(q, dtype=float)
    dots = np.einsum("...i,...i->...", q[..., 1:, :], q[..., :-1, :])
    flips = np.concatenate([np.zeros(q.shape[:-2] + (1,), dtype=bool), dots < 0], axis=-1)
    sign = np.where(np.cumsum(flips, axis=-1) % 2 == 1, -1.0, 1.0)
    first = q[..., 0, :]
    key = np.where(first[..., 3] != 0, first[..., 3],
                   np.where(first[..., 0] != 0, first[..., 0], np.where(first[..., 1] != 0, first[..., 1],
                                                                           first[..., 2])))
    sign = sign * np.where(key < 0, -1.0, 1.0)[..., None]
    return q * sign[..., None]


def rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """Smallest rotation matrix taking direction ``a (3,)`` onto direction ``b (3,)``."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: half a turn about any axis perpendicular to a
        axis = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


# --- derivatives ------------------------------------------------------------------

def _second_derivative(z: FloatArray, h: float) -> FloatArray:
    """Second derivative along axis 1 of ``(S, N, D)``, second order everywhere (N >= 4)."""
    a = np.empty_like(z)
    a[:, 1:-1] = (z[:, 2:] - 2.0 * z[:, 1:-1] + z[:, :-2]) / (h * h)
    a[:, 0] = (2.0 * z[:, 0] - 5.0 * z[:, 1] + 4.0 * z[:, 2] - z[:, 3]) / (h * h)
    a[:, -1] = (2.0 * z[:, -1] - 5.0 * z[:, -2] + 4.0 * z[:, -3] - z[:, -4]) / (h * h)
    return a


def angular_rate(q: FloatArray, h: float) -> FloatArray:
    """World-frame angular velocity of quaternion streams by central differences on SO(3).

    Parameters
    ----------
    q : ndarray, shape (S, N, 4)
        Unit quaternions on a uniform grid of step ``h`` (N >= 3).

    Returns
    -------
    ndarray, shape (S, N, 3)
        ``omega`` with ``dq/dt = 1/2 omega * q``, in rad per unit of ``h``.
        Interior samples use ``log(q[k+1] conj(q[k-1])) / 2h``, the ends the
        one-sided second-order formula in the chart at the end sample.
    """
    out = np.empty(q.shape[:-1] + (3,))
    out[:, 1:-1] = rotvec_from_quat(quat_mul(q[:, 2:], quat_conj(q[:, :-2]))) / (2.0 * h)
    r1 = rotvec_from_quat(quat_mul(q[:, 1], quat_conj(q[:, 0])))
    r2 = rotvec_from_quat(quat_mul(q[:, 2], quat_conj(q[:, 0])))
    out[:, 0] = (4.0 * r1 - r2) / (2.0 * h)
    r1 = rotvec_from_quat(quat_mul(q[:, -2], quat_conj(q[:, -1])))
    r2 = rotvec_from_quat(quat_mul(q[:, -3], quat_conj(q[:, -1])))
    out[:, -1] = -(4.0 * r1 - r2) / (2.0 * h)
    return out


# --- fit --------------------------------------------------------------------------

@dataclass
class BatchFit:
    """DMPs of ``S`` segments of equal length, in the frame the data were given in.

    Attributes
    ----------
    w_lin : ndarray, shape (S, n_basis, 4)
        Weights of position (x, y, z; m) and gripper (rad) forcing terms.
    w_rot : ndarray, shape (S, n_basis, 3)
        Weights of the orientation forcing term (rad).
    start_lin, goal_lin : ndarray, shape (S, 4)
        Start and goal position (m) and gripper (rad).
    start_q, goal_q : ndarray, shape (S, 4)
        Start and goal quaternions, sign-continuous with the demonstration.
    """

    w_lin: FloatArray
    w_rot: FloatArray
    start_lin: FloatArray
    goal_lin: FloatArray
    start_q: FloatArray
    goal_q: FloatArray


def fit_batch(positions: FloatArray, quats: FloatArray, grippers: FloatArray | None = None,
              n_basis: int = N_BASIS, gains: Gains | None = None, mu: float = FIT_MU) -> BatchFit:
    """Fit DMPs to ``S`` segments of ``N`` uniform samples at once.

    Parameters
    ----------
    positions : ndarray, shape (S, N, 3), metres
    quats : ndarray, shape (S, N, 4)
        Unit quaternions ``qx qy qz qw``; sign flips are made continuous first.
    grippers : ndarray, shape (S, N), radians, optional
        Zeros when omitted.
    n_basis : int
    gains : Gains, optional
    mu : float
        Weight of the forcing-term residual against the reproduction residual.

    Returns
    -------
    BatchFit
    """
    g = gains or Gains()
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"positions: expected shape (S, N, 3), got {pos.shape}")
    s_count, n = pos.shape[:2]
    if n < MIN_SAMPLES - 1:
        raise ValueError(f"positions: expected at least {MIN_SAMPLES - 1} samples per segment, got {n}")
    q = np.asarray(quats, dtype=float)
    if q.shape != (s_count, n, 4):
        raise ValueError(f"quats: expected shape ({s_count}, {n}, 4), got {q.shape}")
    q = continuous_quats(q / np.linalg.norm(q, axis=-1, keepdims=True))
    grip = np.zeros((s_count, n)) if grippers is None else np.asarray(grippers, dtype=float)
    lin = np.concatenate([pos, grip[..., None]], axis=-1)
    h = 1.0 / (n - 1)
    goal = lin[:, -1]
    z = lin - goal[:, None]
    v = np.gradient(z, h, axis=1, edge_order=2)
    f_lin = _second_derivative(z, h) + g.alpha * v + g.alpha * g.beta * z
    gq = q[:, -1]
    e = rotvec_from_quat(quat_mul(gq[:, None], quat_conj(q)))
    eta = angular_rate(q, h)
    deta = np.gradient(eta, h, axis=1, edge_order=2)
    f_rot = deta - g.alpha * (g.beta * e - eta)
    p, phi = _design(n, n_basis, g, mu)  # (n_basis, 2N), (N,)
    p_rep, p_frc = p[:, :n], p[:, n:] * (mu / (g.alpha * g.beta))
    # reproduction residual targets: the demo minus the free response from its start at rest.
    # Orientation: eps = -e obeys eps' = eta + nl with nl = (Jr(e)^-1 - I) eta, hence
    # eps'' = -alpha beta eps - alpha eps' + f + (alpha nl + nl'): the linear system of z with a
    # known extra input, evaluated on the demonstration, whose response is subtracted too.
    nl = _jr_inv_minus_identity(e, eta)
    extra = g.alpha * nl + np.gradient(nl, h, axis=1, edge_order=2)  # (S, N, 3)
    resp, _ = _responses(n, extra.transpose(1, 0, 2).reshape(n, -1), g)
    r_lin = z - phi[None, :, None] * z[:, :1, :]
    r_rot = phi[None, :, None] * e[:, :1, :] - e - resp.reshape(n, s_count, 3).transpose(1, 0, 2)

    def solve(r: FloatArray, f: FloatArray) -> FloatArray:  # (S, N, D) -> (S, n_basis, D)
        # one product per segment (stacked matmul), not one over the batch: a segment's weights are
        # then the same bits whatever else is in its batch (chunking, --jobs, Dask)
        return np.matmul(p_rep, np.ascontiguousarray(r)) + np.matmul(p_frc, np.ascontiguousarray(f))

    w = np.concatenate([solve(r_lin, f_lin), solve(r_rot, f_rot)], axis=-1)
    return BatchFit(w_lin=np.ascontiguousarray(w[..., :4]), w_rot=np.ascontiguousarray(w[..., 4:]),
                    start_lin=lin[:, 0].copy(), goal_lin=goal.copy(), start_q=q[:, 0].copy(),
                    goal_q=gq.copy())


# --- rollout ----------------------------------------------------------------------

_BASIS: dict[tuple[int, int, float, float], FloatArray] = {}


def _rollout_basis(m: int, n_basis: int, alpha_x: float, overlap: float) -> FloatArray:
    """:func:`basis` at ``s = 0, 1/m, …, 1`` (cached; read-only), shape (m + 1, n_basis)."""
    key = (m, n_basis, alpha_x, overlap)
    b = _BASIS.get(key)
    if b is None:
        b = basis(np.arange(m + 1) / m, n_basis, alpha_x, overlap)
        b.setflags(write=False)
        if len(_BASIS) > 64:
            _BASIS.clear()
        _BASIS[key] = b
    return b


def _expm(a: FloatArray) -> FloatArray:
    """Matrix exponential of a small square matrix (scaling and squaring, Taylor 20)."""
    norm = float(np.abs(a).sum(axis=1).max())
    sq = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    b = a / (2.0 ** sq)
    out = np.eye(len(a))
    term = np.eye(len(a))
    for k in range(1, 21):
        term = term @ b / k
        out = out + term
    for _ in range(sq):
        out = out @ out
    return out


def _foh(h: float, gains: Gains) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact discretisation over step ``h`` with the input linear between samples.

    Returns ``Phi (2, 2), G0 (2,), G1 (2,)``: ``x[k+1] = Phi x[k] + G0 u[k] + G1 (u[k+1] - u[k]) / h``
    for ``x = (z, z')``.
    """
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1, 0] = -gains.alpha * gains.beta
    a[1, 1] = -gains.alpha
    a[1, 2] = 1.0
    a[2, 3] = 1.0
    e = _expm(a * h)
    return e[:2, :2], e[:2, 2], e[:2, 3]


@dataclass
class BatchRollout:
    """Trajectories of ``S`` DMPs on ``K + 1`` samples of normalised time ``s = k / K``.

    Attributes
    ----------
    lin : ndarray, shape (S, K+1, 4)
        Position (m) and gripper (rad).
    dlin : ndarray, shape (S, K+1, 4)
        Their derivatives by ``s`` (divide by tau for per-second rates).
    quat : ndarray, shape (S, K+1, 4)
    eta : ndarray, shape (S, K+1, 3)
        World-frame angular velocity times tau (rad per unit ``s``).
    """

    lin: FloatArray
    dlin: FloatArray
    quat: FloatArray
    eta: FloatArray


def rollout_batch(w_lin: FloatArray, w_rot: FloatArray, start_lin: FloatArray, goal_lin: FloatArray,
                  start_q: FloatArray, goal_q: FloatArray, steps: int,
                  gains: Gains | None = None, scalar_single: bool = True) -> BatchRollout:
    """Integrate ``S`` DMPs (same number of basis functions) over ``steps`` equal steps of phase time.

    Parameters
    ----------
    w_lin : ndarray, shape (S, n_basis, D)
        Linear forcing weights (position, gripper …).
    w_rot : ndarray, shape (S, n_basis, 3)
    start_lin, goal_lin : ndarray, shape (S, D)
    start_q, goal_q : ndarray, shape (S, 4)
    steps : int
        ``K``; the output has ``K + 1`` samples at ``s = 0, 1/K, …, 1``. Every
        DMP starts at rest.
    gains : Gains, optional
    scalar_single : bool
        Integrate a batch of one on Python floats (several times faster than
        numpy on one action). Its orientation can differ from the batched path
        in the last bits (libm against numpy's sin/cos), so callers that need a
        result independent of the batch size pass False.

    Returns
    -------
    BatchRollout
    """
    g = gains or Gains()
    w_lin = np.asarray(w_lin, dtype=float)
    w_rot = np.asarray(w_rot, dtype=float)
    s_count, n_basis, d = w_lin.shape
    k_steps = int(steps)
    if k_steps < 1:
        raise ValueError(f"steps: expected at least 1, got {steps}")
    h = 1.0 / k_steps
    # orientation substeps keep RK4 accurate on coarse grids (alpha h <= 0.1 per substep)
    sub = max(1, int(math.ceil(g.alpha * h / 0.1 - 1e-9)))
    m_rot = k_steps * sub
    b_rot = _rollout_basis(2 * m_rot, n_basis, g.alpha_x, g.overlap)
    # forcing terms: one BLAS product per action (stacked matmul), the same bits whatever the batch
    f_lin = np.ascontiguousarray(np.matmul(b_rot[::2 * sub], w_lin).transpose(1, 0, 2))  # (K+1, S, D)
    f_rot = np.ascontiguousarray(np.matmul(b_rot, w_rot).transpose(1, 2, 0))  # (2 K sub + 1, 3, S)

    # position and gripper: exact first-order-hold discretisation
    phi, g0, g1 = _foh(h, g)
    p00, p01, p10, p11 = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    a0, a1, b0, b1 = g0[0], g0[1], g1[0], g1[1]
    goal_lin = np.asarray(goal_lin, dtype=float)
    z = np.asarray(start_lin, dtype=float) - goal_lin
    v = np.zeros_like(z)
    zs = np.empty((k_steps + 1, s_count, d))
    vs = np.empty((k_steps + 1, s_count, d))
    zs[0], vs[0] = z, v
    du = np.diff(f_lin, axis=0) / h
    if s_count == 1 and scalar_single:  # one action: the same recursion on Python floats
        zl, vl = z[0].tolist(), v[0].tolist()
        ul, dul = f_lin[:, 0].tolist(), du[:, 0].tolist()
        zo, vo = [zl], [vl]
        dims = range(d)
        for k in range(k_steps):
            u, dk = ul[k], dul[k]
            zl, vl = ([p00 * zl[i] + p01 * vl[i] + a0 * u[i] + b0 * dk[i] for i in dims],
                      [p10 * zl[i] + p11 * vl[i] + a1 * u[i] + b1 * dk[i] for i in dims])
            zo.append(zl)
            vo.append(vl)
        zs[:, 0], vs[:, 0] = zo, vo
        k_steps_lin = 0
    else:
        k_steps_lin = k_steps
    for k in range(k_steps_lin):
        u = f_lin[k]
        z, v = (p00 * z + p01 * v + a0 * u + b0 * du[k], p10 * z + p11 * v + a1 * u + b1 * du[k])
        zs[k + 1], vs[k + 1] = z, v

    # orientation: RK4 on y = (e, eta), e = rotvec(g * conj(q)), e' = -Jr(e)^-1 eta
    goal_q = np.asarray(goal_q, dtype=float)
    y = np.zeros((6, s_count))
    y[:3] = rotvec_from_quat(quat_mul(goal_q, quat_conj(np.asarray(start_q, dtype=float)))).T
    ys = np.empty((k_steps + 1, 6, s_count))
    ys[0] = y
    al, ab = g.alpha, g.alpha * g.beta
    hr = h / sub
    hh, h6 = 0.5 * hr, hr / 6.0
    d1, d2, d3, d4 = (np.empty((6, s_count)) for _ in range(4))
    pi2 = math.pi ** 2
    if s_count == 1 and scalar_single:  # one action: the same scheme on Python floats (numpy overhead dominates)
        ys[:, :, 0] = _rot_rk4_one(y[:, 0].tolist(), f_rot[:, :, 0].tolist(), hr, sub, k_steps, al, ab)
        m_rot = 0
    for k in range(m_rot):
        _rot_rhs(y, f_rot[2 * k], al, ab, d1)
        fm = f_rot[2 * k + 1]
        _rot_rhs(y + hh * d1, fm, al, ab, d2)
        _rot_rhs(y + hh * d2, fm, al, ab, d3)
        _rot_rhs(y + hr * d3, f_rot[2 * k + 2], al, ab, d4)
        y = y + h6 * (d1 + d4 + 2.0 * (d2 + d3))
        e = y[:3]
        th2 = (e * e).sum(axis=0)
        if th2.max() > pi2:  # the same rotation in the shortest-path chart
            th = np.sqrt(th2)
            y[:3] = e * np.where(th > math.pi, 1.0 - 2.0 * math.pi / np.maximum(th, 1e-300), 1.0)
        if (k + 1) % sub == 0:
            ys[(k + 1) // sub] = y
    es = ys[:, :3]
    etas = ys[:, 3:]
    e_all = np.ascontiguousarray(es.transpose(2, 0, 1))  # (S, K+1, 3); contiguous whatever S (same numpy loops)
    quat = quat_mul(quat_from_rotvec(-e_all), goal_q[:, None, :])
    return BatchRollout(lin=(zs + goal_lin[None]).transpose(1, 0, 2), dlin=vs.transpose(1, 0, 2),
                        quat=quat, eta=etas.transpose(2, 0, 1))


def _rot_rk4_one(y0: list[float], f: list[list[float]], hr: float, sub: int, k_steps: int, al: float,
                 ab: float) -> list[list[float]]:
    """:func:`rollout_batch`'s orientation RK4 for one action, on Python floats.

    ``y0`` is ``(e, eta)`` (6 floats), ``f`` the forcing term at every half
    substep (``2 K sub + 1`` rows of 3); returns ``K + 1`` rows of ``(e, eta)``.
    """
    sqrt, tan, pi = math.sqrt, math.tan, math.pi

    def rhs(yv: list[float], fv: list[float]) -> list[float]:
        ex, ey, ez, wx, wy, wz = yv
        th2 = ex * ex + ey * ey + ez * ez + 1e-60
        half = 0.5 * sqrt(th2)
        c = (1.0 - half / tan(half)) / th2
        dot = ex * wx + ey * wy + ez * wz
        return [c * (wx * th2 - ex * dot) - wx - 0.5 * (ey * wz - ez * wy),
                c * (wy * th2 - ey * dot) - wy - 0.5 * (ez * wx - ex * wz),
                c * (wz * th2 - ez * dot) - wz - 0.5 * (ex * wy - ey * wx),
                ab * ex - al * wx + fv[0], ab * ey - al * wy + fv[1], ab * ez - al * wz + fv[2]]

    hh, h6 = 0.5 * hr, hr / 6.0
    y = list(y0)
    out = [list(y)]
    for k in range(k_steps * sub):
        fa, fm, fb = f[2 * k], f[2 * k + 1], f[2 * k + 2]
        a = rhs(y, fa)
        b = rhs([y[i] + hh * a[i] for i in range(6)], fm)
        c = rhs([y[i] + hh * b[i] for i in range(6)], fm)
        d = rhs([y[i] + hr * c[i] for i in range(6)], fb)
        y = [y[i] + h6 * (a[i] + d[i] + 2.0 * (b[i] + c[i])) for i in range(6)]
        th2 = y[0] * y[0] + y[1] * y[1] + y[2] * y[2]
        if th2 > pi * pi:
            th = sqrt(th2)
            k2 = 1.0 - 2.0 * pi / th
            y[0], y[1], y[2] = y[0] * k2, y[1] * k2, y[2] * k2
        if (k + 1) % sub == 0:
            out.append(list(y))
    return out


def _jr_inv_minus_identity(e: FloatArray, w: FloatArray) -> FloatArray:
    """``(J_r(e)^-1 - I) w = 1/2 e x w + c e x (e x w)`` for arrays of shape (..., 3)."""
    th2 = np.einsum("...i,...i->...", e, e)[..., None] + 1e-60
    half = 0.5 * np.sqrt(th2)
    c = (1.0 - half / np.tan(half)) / th2
    dot = np.einsum("...i,...i->...", e, w)[..., None]
    return 0.5 * np.cross(e, w) + c * (e * dot - w * th2)


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def _rot_rhs(y: FloatArray, f: FloatArray, alpha: float, ab: float, out: FloatArray) -> None:
    """Right-hand side of the orientation DMP in exponential coordinates, into ``out``.

    ``y = (e, eta)``, shape (6, S): ``e' = -J_r(e)^-1 eta`` with
    ``J_r^-1(e) w = w + 1/2 e x w + c e x (e x w)``,
    ``c = (1 - (t/2) cot(t/2)) / t^2`` (t = |e|), and
    ``eta' = alpha beta e - alpha eta + f``.
    """
    e = y[:3]
    w = y[3:]
    th2 = (e * e).sum(axis=0) + 1e-60
    half = 0.5 * np.sqrt(th2)
    c = (1.0 - half / np.tan(half)) / th2
    dot = (e * w).sum(axis=0)
    cr = e[_I1] * w[_I2] - e[_I2] * w[_I1]
    out[:3] = c * (w * th2 - e * dot) - w - 0.5 * cr
    out[3:] = ab * e - alpha * w + f


# --- actions: fitting tables ------------------------------------------------------

@dataclass
class _Seg:
    name: str
    label: str
    arm: str
    demo: str
    start: int
    stop: int
    t: FloatArray
    pos: FloatArray
    quat: FloatArray
    jaw: FloatArray | None
    target: str | None
    frame_pose: FloatArray  # (7,)


def _frame_pose_at(sel: pd.DataFrame, demo: str, obj: str, t: float, where: str) -> FloatArray:
    """Pose ``(7,)`` of object ``obj`` at time ``t`` (s) from its rows ``sel`` of the objects table in ``demo``."""
    from surgcli.kinematics import interp_linear, slerp

    if "ok" in sel.columns:
        sel = sel[sel["ok"].fillna(True).astype(bool)]
    if len(sel) == 0:
        raise DataError(f"{where}: objects table has no pose of object {obj!r} in demo {demo!r}")
    sel = sel.sort_values("t")
    ts = sel["t"].to_numpy(dtype=float)
    tol = 0.5 * float(np.median(np.diff(ts))) if len(ts) > 1 else 0.05
    if t < ts[0] - tol or t > ts[-1] + tol:
        raise DataError(f"{where}: object {obj!r} in demo {demo!r} is observed for t in "
                        f"[{ts[0]:.3f}, {ts[-1]:.3f}] s, not at the segment start t = {t:.3f} s")
    tc = np.array([min(max(t, ts[0]), ts[-1])])
    p = interp_linear(ts, sel[["x", "y", "z"]].to_numpy(dtype=float), tc)[0]
    q = slerp(ts, sel[["qx", "qy", "qz", "qw"]].to_numpy(dtype=float), tc)[0]
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise DataError(f"{where}: object {obj!r} in demo {demo!r} has no finite pose at t = {t:.3f} s")
    return np.concatenate([p, q])


def _parse_targets(targets: Mapping[str, str] | Sequence[str] | None) -> dict[str, str]:
    if targets is None:
        return {}
    if isinstance(targets, Mapping):
        return {str(k): str(v) for k, v in targets.items()}
    out: dict[str, str] = {}
    for t in targets:
        label, sep, obj = str(t).partition("=")
        if not sep or not label or not obj:
            raise UsageError(f"--target: expected LABEL=OBJECT (LABEL may be '*'), got {t!r}")
        out[label.strip()] = obj.strip()
    return out


class _Extractor:
    """Cut a segments table's segments out of demonstrations, a chunk of whole demos at a time.

    The selection (labels, arms) is made once, against the first chunk's
    columns. Names, skipped segments and the demos seen are kept across chunks,
    so a stream of chunks is checked as one table would be (:meth:`finish`).
    """

    def __init__(self, segments: pd.DataFrame, arm: str | None, labels: Sequence[str] | None,
                 objects: pd.DataFrame | None, targets: dict[str, str], source: str) -> None:
        segs = segments
        if labels:
            want = [str(x) for x in labels]
            segs = segs[segs["label"].astype(str).isin(want)]
            if len(segs) == 0:
                found = sorted(map(str, segments["label"].unique()))
                raise DataError(f"segments: no segment has label {', '.join(want)}; found {', '.join(found)}")
        self.segments, self.arm, self.objects, self.targets, self.source = segs, arm, objects, targets, source
        self.by_demo: dict[str, list[tuple[int, Any, str]]] | None = None
        self.several = False
        self.names: set[str] = set()
        self.seen: set[str] = set()
        self.skipped = 0
        self.count = 0
        self._objects_of: dict[tuple[str, str], Any] | None = None
        self.planned: int | None = None

    def _object_rows(self, demo: str, obj: str) -> pd.DataFrame:
        """The objects table's rows of ``obj`` in ``demo`` (indexed once, not searched per segment)."""
        assert self.objects is not None
        if self._objects_of is None:
            o = self.objects
            self._objects_of = o.groupby([o["demo"].astype(str), o["object"].astype(str)], sort=False).indices
        return self.objects.iloc[self._objects_of.get((demo, obj), np.zeros(0, dtype=np.int64))]

    def _select(self, columns: Sequence[str]) -> dict[str, list[tuple[int, Any, str]]]:
        """The (order key, segment row, arm) to learn, by demo."""
        from surgcli.schema import arms as arms_of

        cols = set(columns)
        full = [a for a in arms_of(columns) if all(f"{a}_{f}" in cols for f in ("x", "y", "z", "qx", "qy", "qz", "qw"))]
        if not full:
            raise DataError(f"{self.source}: demonstrations have no arm with position and quaternion columns "
                            f"({{arm}}_x … {{arm}}_qw)")
        arm = self.arm
        if arm is not None and arm not in full:
            raise UsageError(f"--arm: expected one of {', '.join(full)}, got {arm!r}")
        segs = self.segments
        has_arm_col = "arm" in segs.columns
        by_demo: dict[str, list[tuple[int, Any, str]]] = {}
        key = 0
        arms_used: set[str] = set()
        for r in segs.itertuples(index=False):
            row_arm = getattr(r, "arm", None) if has_arm_col else None
            if row_arm is not None and row_arm == row_arm:  # not NaN
                # one arm, or several joined by '+' (motion cues of arms combined): each of them
                named = str(row_arm).split("+")
                for a in named:
                    if a not in full:
                        raise DataError(f"segments: segment {r.demo}/{r.index} names arm {row_arm!r}; the "
                                        f"demonstrations have {', '.join(full)}")
                use = [a for a in full if a in named and (arm is None or a == arm)]  # table order
            else:
                use = [arm] if arm is not None else full
            for a in use:
                by_demo.setdefault(str(r.demo), []).append((key, r, a))
                arms_used.add(a)
                key += 1
        if not by_demo:
            raise DataError("segments: no segment to learn from (after --arm and --labels)")
        self.several = len(arms_used) > 1
        self.planned = key  # actions to learn, short segments included
        return by_demo

    def cut(self, demos: pd.DataFrame) -> list[tuple[int, _Seg]]:
        """The segments of the demos in ``demos`` (whole demos, rows contiguous), with their order keys."""
        if self.by_demo is None:
            self.by_demo = self._select(list(demos.columns))
        demo_col = demos["demo"].to_numpy()
        if not len(demo_col):
            return []
        change = np.flatnonzero(demo_col[1:] != demo_col[:-1]) + 1
        bounds = np.concatenate([[0], change, [len(demo_col)]])
        frames_all = demos["frame"].to_numpy()
        t_all = demos["t"].to_numpy(dtype=float)
        cache: dict[str, FloatArray] = {}

        def col(name: str) -> FloatArray:
            if name not in cache:
                cache[name] = demos[name].to_numpy(dtype=float)
            return cache[name]

        out: list[tuple[int, _Seg]] = []
        for b0, b1 in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
            demo = str(demo_col[b0])
            self.seen.add(demo)
            fr = frames_all[b0:b1]
            for key, r, a in self.by_demo.get(demo, ()):
                where = f"segment {demo}/{r.index} ({r.label})"
                i0 = b0 + int(np.searchsorted(fr, int(r.start)))
                i1 = b0 + int(np.searchsorted(fr, int(r.stop)))
                if int(r.stop) > int(fr[-1]) + 1:
                    raise DataError(f"{where}: stop frame {r.stop} is past the demo's last frame {fr[-1]}")
                if i1 - i0 < MIN_SAMPLES:
                    self.skipped += 1
                    continue
                pos = np.stack([col(f"{a}_{f}")[i0:i1] for f in ("x", "y", "z")], axis=1)
                quat = np.stack([col(f"{a}_{f}")[i0:i1] for f in ("qx", "qy", "qz", "qw")], axis=1)
                jaw = col(f"{a}_jaw")[i0:i1].copy() if f"{a}_jaw" in demos.columns else None
                bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(quat).all(axis=1))
                if jaw is not None:
                    bad |= ~np.isfinite(jaw)
                if bad.any():
                    k = int(np.flatnonzero(bad)[0])
                    raise DataError(f"{where}: arm {a} has a missing (NaN) pose or jaw at frame {fr[i0 - b0 + k]}")
                name = f"{demo}/{r.index}" + (f"/{a}" if self.several else "")
                if name in self.names:
                    raise DataError(f"{where}: action name {name!r} is not unique (repeated segment index?)")
                self.names.add(name)
                label = str(r.label)
                target = self.targets.get(label, self.targets.get("*"))
                t = t_all[i0:i1] - t_all[i0]
                if target is not None and self.objects is not None:
                    fp = _frame_pose_at(self._object_rows(demo, target), demo, target, float(t_all[i0]), where)
                else:
                    fp = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
                out.append((key, _Seg(name, label, a, demo, int(r.start), int(r.stop), t, pos, quat, jaw,
                                      target, fp)))
                self.count += 1
        return out

    def finish(self) -> None:
        """Checks over the whole stream: every segment's demo was seen, something was learned."""
        by_demo = self.by_demo or {}
        for demo, rows in by_demo.items():
            if demo not in self.seen:
                r = rows[0][1]
                raise DataError(f"segment {demo}/{r.index} ({r.label}): demo {demo!r} is not in the "
                                "demonstrations table")
        if self.skipped:
            log.warning(f"skipped {self.skipped} segment(s) shorter than {MIN_SAMPLES} samples")
        if not self.count:
            raise DataError(f"segments: every segment is shorter than {MIN_SAMPLES} samples")


def _to_local(frame_pose: FloatArray, pos: FloatArray, quat: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Express world poses in the frame ``frame_pose (7,)``: ``p' = R^T (p - o)``, ``q' = conj(qF) q``."""
    qf = frame_pose[3:]
    qc = quat_conj(qf)
    return quat_rotate(np.broadcast_to(qc, pos.shape[:-1] + (4,)), pos - frame_pose[:3]), quat_mul(qc, quat)


def _to_world(frame_pose: FloatArray, pos: FloatArray, quat: FloatArray) -> tuple[FloatArray, FloatArray]:
    qf = frame_pose[3:]
    return (quat_rotate(np.broadcast_to(qf, pos.shape[:-1] + (4,)), pos) + frame_pose[:3],
            quat_mul(np.broadcast_to(qf, quat.shape), quat))


def _uniform(t: FloatArray, pos: FloatArray, quat: FloatArray,
             jaw: FloatArray | None) -> tuple[FloatArray, FloatArray, FloatArray | None, bool]:
    """Resample onto ``len(t)`` uniform times if the stamps are irregular (> 0.1 % of dt)."""
    from surgcli.kinematics import interp_linear, slerp

    n = len(t)
    dt = np.diff(t)
    nominal = (t[-1] - t[0]) / (n - 1)
    if np.max(np.abs(dt - nominal)) <= 1e-3 * nominal:
        return pos, quat, jaw, False
    tu = np.linspace(t[0], t[-1], n)
    pos = interp_linear(t, pos, tu)
    quat = slerp(t, quat, tu)
    if jaw is not None:
        jaw = interp_linear(t, jaw, tu)[:, 0]
    return pos, quat, jaw, True


def _fit_group(group: tuple[FloatArray, FloatArray, FloatArray], n_basis: int
               ) -> tuple[BatchFit, FloatArray, FloatArray, FloatArray]:
    """Fit and reproduce one batch of equal-length segments (a plain function for workers).

    ``group`` is ``(pos (S, N, 3), quat (S, N, 4), jaw (S, N))``; returns the fit
    and the position (m), orientation (rad) and gripper (rad) errors, each (S, N).
    """
    pos, quat, jaw = group
    n = pos.shape[1]
    fit = fit_batch(pos, quat, jaw, n_basis)
    # the batched path even for one segment: errors then do not depend on what shares the batch
    rep = rollout_batch(fit.w_lin, fit.w_rot, fit.start_lin, fit.goal_lin, fit.start_q, fit.goal_q, n - 1,
                        scalar_single=False)
    qc = continuous_quats(quat / np.linalg.norm(quat, axis=-1, keepdims=True))
    perr = np.linalg.norm(rep.lin[..., :3] - pos, axis=-1)
    oerr = np.linalg.norm(rotvec_from_quat(quat_mul(rep.quat, quat_conj(qc))), axis=-1)
    gerr = np.abs(rep.lin[..., 3] - jaw)
    return fit, perr, oerr, gerr


@dataclass
class _Batch:
    """Equal-length segments of one chunk of demos, ready to fit (a work item; picklable)."""

    keys: list[int]
    segs: list[_Seg]  # with pos, quat, jaw as fitted: uniform, in the target frame
    n_basis: int

    def describe(self) -> str:
        return f"segments of {len(self.segs[0].t)} samples ({self.segs[0].name} …)"


def _prepare(sg: _Seg) -> tuple[_Seg, bool]:
    """The segment as fitted (uniform samples, in its target's frame), and whether it was resampled."""
    from dataclasses import replace

    pos, quat, jaw, changed = _uniform(sg.t, sg.pos, sg.quat, sg.jaw)
    if sg.target is not None:
        pos, quat = _to_local(sg.frame_pose, pos, quat)
    return replace(sg, pos=pos, quat=quat, jaw=jaw), changed


def _fit_batch(batch: _Batch) -> list[tuple[int, ActionDescriptor]]:
    """Fit one batch and describe its actions (a plain function for workers), with their order keys."""
    from surgcli.library import ActionDescriptor

    segs = batch.segs
    n = len(segs[0].t)
    pos = np.stack([sg.pos for sg in segs])
    jaw = np.stack([_or_zeros(sg.jaw, n) for sg in segs])
    fit, perr, oerr, gerr = _fit_group((pos, np.stack([sg.quat for sg in segs]), jaw), batch.n_basis)
    out = []
    for j, (key, sg) in enumerate(zip(batch.keys, segs, strict=True)):
        has_jaw = sg.jaw is not None
        out.append((key, ActionDescriptor(
            name=sg.name, label=sg.label, arm=sg.arm, tau=float(sg.t[-1] - sg.t[0]), n_basis=batch.n_basis,
            start_position=fit.start_lin[j, :3].copy(), start_orientation=fit.start_q[j].copy(),
            start_gripper=float(fit.start_lin[j, 3]) if has_jaw else None,
            goal_position=fit.goal_lin[j, :3].copy(), goal_orientation=fit.goal_q[j].copy(),
            goal_gripper=float(fit.goal_lin[j, 3]) if has_jaw else None,
            weights_position=fit.w_lin[j, :, :3].copy(), weights_orientation=fit.w_rot[j].copy(),
            weights_gripper=fit.w_lin[j, :, 3:4].copy() if has_jaw else None,
            target_object=sg.target,
            frame_name=sg.target if sg.target is not None else "world",
            frame_pose=sg.frame_pose.copy(),
            source={"demo": sg.demo, "start": sg.start, "stop": sg.stop, "samples": int(n)},
            fit={"position_rmse_m": float(np.sqrt(np.mean(perr[j] ** 2))),
                 "position_p95_m": float(np.percentile(perr[j], 95)),
                 "position_max_m": float(perr[j].max()),
                 "orientation_rmse_rad": float(np.sqrt(np.mean(oerr[j] ** 2))),
                 "orientation_max_rad": float(oerr[j].max()),
                 "gripper_max_rad": float(gerr[j].max()) if has_jaw else None,
                 "goal_position_error_m": float(perr[j, -1]),
                 "extent_m": float(np.linalg.norm(pos[j] - pos[j, 0], axis=-1).max())},
        )))
    return out


def _or_zeros(a: FloatArray | None, n: int) -> FloatArray:
    return np.zeros(n) if a is None else a


def fit_actions(demos: pd.DataFrame | Iterable[pd.DataFrame], segments: pd.DataFrame, arm: str | None = None,
                labels: Sequence[str] | None = None, n_basis: int = N_BASIS,
                objects: pd.DataFrame | None = None,
                targets: Mapping[str, str] | Sequence[str] | None = None,
                source: str = "<demonstrations>", jobs: int = 1, scheduler: str | None = None,
                keep_going: bool = False, on_progress: Any = None,
                failures: list[Any] | None = None) -> Library:
    """Learn one action descriptor per segment (and arm).

    Parameters
    ----------
    demos : DataFrame, or iterable of DataFrame
        A demonstrations table (``demo, frame, t, {arm}_x … {arm}_qw[, {arm}_jaw]``),
        or its chunks of whole demos (:func:`surgcli.schema.iter_chunks`): memory
        then holds one chunk and the actions, not the table.
    segments : DataFrame
        A segments table (``demo, index, label, start, stop[, arm]``; frames,
        stop exclusive). A row with an ``arm`` uses only that arm, or those
        arms when it names several joined by ``+`` (``surg segment --method
        motion`` combining the cues of two arms).
    arm : str, optional
        Learn only this arm; default every arm with pose columns.
    labels : sequence of str, optional
        Learn only segments with these labels.
    n_basis : int
        Basis functions per degree of freedom.
    objects : DataFrame, optional
        An objects table (``demo, t, object, x … qw``) for ``targets``.
    targets : mapping or sequence of ``"LABEL=OBJECT"``, optional
        Segments with LABEL (``*`` = any) are expressed in the frame of OBJECT,
        posed at the segment's first sample.
    jobs, scheduler, keep_going, on_progress, failures : optional
        ``on_progress(done, total)`` counts segments. Fit the batches of equal-length segments in ``jobs``
        processes or on a Dask scheduler (:func:`surgcli.parallel.imap_items`).
        A segment's action does not depend on what shares its batch, so the
        library is the same, bit for bit, with any ``jobs``, scheduler or
        chunking. With ``keep_going`` a failed batch is skipped and appended to
        ``failures``.

    Returns
    -------
    Library
        Actions named ``{demo}/{index}`` (``{demo}/{index}/{arm}`` when several
        arms are learned), in segment order; each with its reproduction error
        under ``fit``.
    """
    import pandas as pd

    from surgcli.library import Library
    from surgcli.parallel import imap_items

    if n_basis < 1:
        raise UsageError(f"--n-basis: expected a positive integer, got {n_basis}")
    tg = _parse_targets(targets)
    if tg and objects is None:
        raise UsageError("--target needs --objects OBJECTS.parquet (the tracked object poses)")
    if objects is not None and not tg:
        object_names = sorted(map(str, objects["object"].unique()))
        if len(object_names) != 1:
            raise UsageError(f"--objects: give --target LABEL=OBJECT; the table has objects "
                             f"{', '.join(object_names)}")
        tg = {"*": object_names[0]}
    for c in ("demo", "label", "start", "stop"):
        if c not in segments.columns:
            raise DataError(f"segments: no column {c!r} (expected demo, index, label, start, stop)")
    if "index" not in segments.columns:
        from surgcli.schema import complete_segments

        segments = complete_segments(segments)
    extractor = _Extractor(segments, arm, labels, objects, tg, source)
    chunks: Iterable[pd.DataFrame] = [demos] if isinstance(demos, pd.DataFrame) else demos
    resampled = 0

    def batches() -> Iterator[_Batch]:
        # Segments wait across chunks for others of their length: a batch is one Python loop of the
        # reproduction rollout whatever its size, so many small per-chunk batches cost many times the
        # time. A batch leaves at BATCH_SEGMENTS segments, the largest waiting one whenever more than
        # PENDING_SAMPLES samples wait (memory), and the rest at the end. Which segments share a batch
        # does not change their actions (see fit_batch).
        nonlocal resampled
        waiting: dict[int, _Batch] = {}
        samples = 0
        for chunk in chunks:
            for key, found in extractor.cut(chunk):
                sg, changed = _prepare(found)
                resampled += changed
                n = len(sg.t)
                w = waiting.setdefault(n, _Batch([], [], n_basis))
                w.keys.append(key)
                w.segs.append(sg)
                samples += n
                if len(w.segs) >= BATCH_SEGMENTS:
                    samples -= n * len(w.segs)
                    yield waiting.pop(n)
            while samples > PENDING_SAMPLES:
                n = max(waiting, key=lambda m: m * len(waiting[m].segs))
                samples -= n * len(waiting[n].segs)
                yield waiting.pop(n)
        for n in sorted(waiting):
            yield waiting[n]

    got: list[tuple[int, ActionDescriptor]] = []
    fails: list[Any] = failures if failures is not None else []
    for part in imap_items(_fit_batch, batches(), jobs=jobs, scheduler=scheduler, keep_going=keep_going,
                           describe=_Batch.describe, failures=fails):
        got.extend(part)
        if on_progress is not None:  # in segments (known once the first chunk is read), not batches
            on_progress(len(got) + extractor.skipped, extractor.planned)
    extractor.finish()
    if resampled:
        log.info(f"resampled {resampled} segment(s) with irregular time stamps onto a uniform grid")
    got.sort(key=lambda ka: ka[0])
    return Library(actions=[a for _, a in got], dmp=constants())


def learn_dmp(demos: str | os.PathLike[str], segments: str | os.PathLike[str],
              output: str | os.PathLike[str], arm: str | None = None, labels: Sequence[str] | None = None,
              n_basis: int = N_BASIS, objects: str | os.PathLike[str] | None = None,
              targets: Sequence[str] | None = None, jobs: int = 1, scheduler: str | None = None,
              keep_going: bool = False, on_progress: Any = None,
              demos_per_chunk: int = DEMOS_PER_CHUNK) -> Library:
    """``surg learn-dmp``: stream the demonstrations, :func:`fit_actions`, write the library.

    The demonstrations are read ``demos_per_chunk`` whole demos at a time, only
    the columns the fit uses (:func:`surgcli.schema.iter_chunks`); the segments
    and objects tables are read whole. The library is written as JSON or
    Parquet by the output's suffix. ``jobs``/``scheduler``/``keep_going`` as for
    :func:`fit_actions`; with ``keep_going`` the library of what succeeded is
    written, then a :class:`DataError` names the batches that failed.
    """
    from surgcli.library import check_library_path, write_library
    from surgcli.parallel import Failure, check_failures
    from surgcli.schema import SETPOINT_FIELDS, iter_chunks, read_table

    check_library_path(output)
    if targets and objects is None:
        raise UsageError("--target needs --objects OBJECTS.parquet (the tracked object poses)")
    # only what the fit uses: {arm}_x … {arm}_qw and {arm}_jaw; the first chunk is read (and
    # checked) before the other tables, so that a wrong demonstrations table is named first
    stream = iter_chunks(demos, kind="demonstrations", demos_per_chunk=demos_per_chunk,
                         select=lambda c: c.rpartition("_")[2] in SETPOINT_FIELDS)
    chunks = itertools.chain([next(stream)], stream)
    s = read_table(segments, kind="segments")
    o = read_table(objects, kind="objects").df if objects is not None else None
    failures: list[Failure] = []
    lib = fit_actions((c.df for c in chunks), s.df, arm=arm, labels=labels, n_basis=n_basis, objects=o, targets=targets,
                      source=str(demos), jobs=jobs, scheduler=scheduler, keep_going=keep_going,
                      on_progress=on_progress, failures=failures)
    if not lib.actions:
        check_failures(failures, None, "batches of segments", written=False)
    lib.meta = {"demonstrations": str(demos), "segments": str(segments),
                **({"objects": str(objects)} if objects is not None else {})}
    write_library(lib, output)
    p95 = np.array([a.fit["position_p95_m"] for a in lib.actions])
    omax = np.array([a.fit["orientation_max_rad"] for a in lib.actions])
    log.info(f"learned {len(lib.actions)} action(s); reproduction: position p95 median "
             f"{np.median(p95) * 1e3:.3g} mm (worst {p95.max() * 1e3:.3g} mm), orientation max median "
             f"{np.degrees(np.median(omax)):.3g} deg")
    check_failures(failures, None, "batches of segments")
    return lib


# --- actions: rollout -------------------------------------------------------------

def _pose(values: Sequence[float] | FloatArray | None, sizes: tuple[int, ...], option: str) -> FloatArray | None:
    if values is None:
        return None
    v = np.asarray(values, dtype=float).ravel()
    if len(v) not in sizes:
        raise UsageError(f"{option}: expected {' or '.join(map(str, sizes))} numbers, got {len(v)}")
    if not np.isfinite(v).all():
        raise UsageError(f"{option}: expected finite numbers, got {', '.join(map(str, v))}")
    if len(v) >= 7:
        n = float(np.linalg.norm(v[3:7]))
        if abs(n - 1.0) > 1e-3:
            raise UsageError(f"{option}: quaternion qx,qy,qz,qw has norm {n:.6g} (expected a unit quaternion)")
        v[3:7] /= n
    return v


@dataclass
class _Plan:
    action: ActionDescriptor
    dmp: BatchFit  # a batch of one
    frame: FloatArray
    tau: float
    steps: int


def similarity(demo_start: FloatArray, demo_goal: FloatArray, new_start: FloatArray, new_goal: FloatArray,
               extent: float | None = None) -> tuple[FloatArray, float]:
    """Rotation ``R (3, 3)`` and scale ``s`` mapping the demo's start->goal onto the new one.

    A demonstration whose start->goal distance is below
    :data:`SIMILARITY_MIN_RATIO` times ``extent`` (its largest distance from the
    start), or either vector being zero, gives ``(I, 1)``: the new goal is then
    a translation and the spring term absorbs the change.
    """
    d = np.asarray(demo_goal, dtype=float) - demo_start
    dn = np.asarray(new_goal, dtype=float) - new_start
    nd, nn = float(np.linalg.norm(d)), float(np.linalg.norm(dn))
    ext = float(extent) if extent is not None else nd
    if nd <= 1e-12 or nn <= 1e-12 or nd < SIMILARITY_MIN_RATIO * ext:
        return np.eye(3), 1.0
    if np.allclose(d, dn, rtol=0.0, atol=1e-15):
        return np.eye(3), 1.0
    return rotation_between(d, dn), nn / nd


def _plan(action: ActionDescriptor, start: FloatArray | None, goal: FloatArray | None,
          frame: FloatArray | None, dt: float, duration: float | None, keep_speed: bool,
          gains: Gains) -> _Plan:
    fr = action.frame_pose if frame is None else frame
    s_pos, s_q = action.start_position, action.start_orientation
    s_g = action.start_gripper if action.start_gripper is not None else 0.0
    if start is not None:  # world coordinates -> the action's frame
        s_pos, s_q = _to_local(fr, start[None, :3], start[None, 3:7])
        s_pos, s_q = s_pos[0], s_q[0]
        if len(start) == 8:
            s_g = float(start[7])
    g_pos, g_q = action.goal_position, action.goal_orientation
    g_g = action.goal_gripper if action.goal_gripper is not None else 0.0
    if goal is not None:
        g_pos = goal[:3]
        if len(goal) >= 7:
            g_q = goal[3:7]
        if len(goal) == 8:
            g_g = float(goal[7])
    # orientation goal on the same side as the start for a continuous output
    if float(np.dot(g_q, s_q)) < 0:
        g_q = -g_q
    wp = action.weights_position
    extent = float(action.fit.get("extent_m") or 0.0) if action.fit else 0.0
    if not extent:
        extent = float(np.linalg.norm(action.goal_position - action.start_position))
    rot, scale = similarity(action.start_position, action.goal_position, s_pos, g_pos, extent)
    wp = scale * wp @ rot.T
    wg = action.weights_gripper if action.weights_gripper is not None else np.zeros((action.n_basis, 1))
    tau = action.tau
    if duration is not None:
        tau = float(duration)
    elif keep_speed:
        tau = action.tau * scale
    if not tau > 0:
        raise UsageError(f"duration: expected a positive number of seconds, got {tau}")
    steps = max(1, int(round(tau / dt)))
    dmp = BatchFit(w_lin=np.concatenate([wp, wg], axis=1)[None], w_rot=action.weights_orientation[None],
                   start_lin=np.append(s_pos, s_g)[None], goal_lin=np.append(g_pos, g_g)[None],
                   start_q=s_q[None], goal_q=g_q[None])
    return _Plan(action, dmp, fr, tau, steps)


def _run(plan: _Plan, gains: Gains) -> dict[str, FloatArray]:
    d = plan.dmp
    r = rollout_batch(d.w_lin, d.w_rot, d.start_lin, d.goal_lin, d.start_q, d.goal_q, plan.steps, gains)
    pos, quat = _to_world(plan.frame, r.lin[0, :, :3], r.quat[0])
    qf = np.broadcast_to(plan.frame[3:], pos.shape[:-1] + (4,))
    vel = quat_rotate(qf, r.dlin[0, :, :3]) / plan.tau
    omega = quat_rotate(qf, r.eta[0]) / plan.tau
    t = np.arange(plan.steps + 1) * (plan.tau / plan.steps)
    jaw: FloatArray = r.lin[0, :, 3] if plan.action.weights_gripper is not None else np.full(len(t), np.nan)
    return {"t": t.astype(float), "pos": pos, "quat": quat, "vel": vel, "omega": omega, "jaw": jaw}


def _default_dt(action: ActionDescriptor) -> float:
    n = action.source.get("samples") if action.source else None
    if n and int(n) > 1:
        return action.tau / (int(n) - 1)
    return min(0.01, action.tau / 100.0)


def _frame_df(arm: str, name: str, parts: Sequence[dict[str, Any]]) -> pd.DataFrame:
    import pandas as pd

    t = np.concatenate([p["t"] for p in parts])
    cols: dict[str, Any] = {"demo": name, "frame": np.arange(len(t), dtype=np.int64), "t": t}
    for key, fields in (("pos", ("x", "y", "z")), ("quat", ("qx", "qy", "qz", "qw")),
                        ("vel", ("vx", "vy", "vz")), ("omega", ("wx", "wy", "wz"))):
        arr = np.concatenate([p[key] for p in parts])
        for i, f in enumerate(fields):
            cols[f"{arm}_{f}"] = arr[:, i]
    jaw = np.concatenate([p["jaw"] for p in parts])
    if np.isfinite(jaw).any():
        cols[f"{arm}_jaw"] = jaw
    cols["gesture"] = np.concatenate([np.full(len(p["t"]), p["label"], dtype=object) for p in parts])  # type: ignore[arg-type]
    return pd.DataFrame(cols)


def rollout(action: ActionDescriptor, start: Sequence[float] | None = None, goal: Sequence[float] | None = None,
            frame: Sequence[float] | None = None, dt: float | None = None, duration: float | None = None,
            keep_speed: bool = False, gains: Gains | None = None) -> pd.DataFrame:
    """Roll out one action, optionally to a new start, goal, frame and duration.

    Parameters
    ----------
    action : ActionDescriptor
    start : sequence of 7 or 8 floats, optional
        ``x, y, z, qx, qy, qz, qw[, jaw]`` in world (robot base) coordinates;
        default the demonstrated start carried by ``frame``.
    goal : sequence of 3, 7 or 8 floats, optional
        ``x, y, z[, qx, qy, qz, qw[, jaw]]`` in the action's reference frame
        (the target object's frame; the world for an action without one).
        The position forcing term is mapped by the similarity transform of the
        demonstrated start->goal onto the new one.
    frame : sequence of 7 floats, optional
        New world pose ``x, y, z, qx, qy, qz, qw`` of the reference frame
        (re-registration); default its demonstrated pose.
    dt : float, optional
        Output sample interval, s; default the demonstration's.
    duration : float, optional
        Duration, s; default ``tau``. Exclusive with ``keep_speed``.
    keep_speed : bool
        Scale time by the start->goal distance (the similarity scale), so
        velocities stay like the demonstration's.

    Returns
    -------
    DataFrame
        A demonstrations table of one demo (``action.name``): ``frame, t,
        {arm}_x … _qw, _vx … _wz[, _jaw], gesture`` (the action's label).
    """
    g = gains or Gains()
    if duration is not None and keep_speed:
        raise UsageError("--duration and --keep-speed are exclusive")
    if dt is not None and not dt > 0:
        raise UsageError(f"--dt: expected a positive number of seconds, got {dt}")
    if duration is not None and not duration > 0:
        raise UsageError(f"--duration: expected a positive number of seconds, got {duration}")
    plan = _plan(action, _pose(start, (7, 8), "--start"), _pose(goal, (3, 7, 8), "--goal"),
                 _pose(frame, (7,), "--frame"), dt or _default_dt(action), duration, keep_speed, g)
    part = _run(plan, g)
    part["label"] = action.label  # type: ignore[assignment]
    return _frame_df(action.arm, action.name, [part])


def rollout_sequence(actions: Sequence[ActionDescriptor], start: Sequence[float] | None = None,
                     frames: Sequence[Sequence[float] | None] | Sequence[float] | None = None,
                     goals: Sequence[Sequence[float] | None] | None = None, dt: float | None = None,
                     keep_speed: bool = False, gains: Gains | None = None) -> pd.DataFrame:
    """Chain actions: each starts, at rest, where the previous one ended.

    Parameters
    ----------
    actions : sequence of ActionDescriptor
        All of one arm.
    start : sequence of 7 or 8 floats, optional
        World start of the first action (default its demonstrated start).
    frames : one frame (7 floats) for all, or one per action (None = demonstrated), optional
    goals : one goal (or None) per action, optional
    dt : float, optional
        Common sample interval; default the first action's.
    keep_speed : bool

    Returns
    -------
    DataFrame
        One demo named ``"A+B+C"``; the first sample of each later action (the
        join, equal to the previous last sample) is dropped, so ``t`` is
        continuous and strictly increasing. ``gesture`` holds each sample's
        action label.
    """
    g = gains or Gains()
    if not actions:
        raise UsageError("--sequence: expected at least one action name")
    arms = {a.arm for a in actions}
    if len(arms) > 1:
        raise UsageError(f"--sequence: actions must share one arm, got {', '.join(sorted(arms))}")
    n = len(actions)
    if frames is None:
        fl: list[Sequence[float] | None] = [None] * n
    elif len(frames) and not isinstance(frames[0], (list, tuple, np.ndarray)) and frames[0] is not None:
        fl = [frames] * n  # type: ignore[list-item]
    else:
        fl = list(frames)  # type: ignore[arg-type]
    gl = list(goals) if goals is not None else [None] * n
    if len(fl) != n or len(gl) != n:
        raise UsageError(f"--sequence: expected {n} frames and goals, got {len(fl)} and {len(gl)}")
    step = dt or _default_dt(actions[0])
    if not step > 0:
        raise UsageError(f"--dt: expected a positive number of seconds, got {dt}")
    cur = _pose(start, (7, 8), "--start")
    parts = []
    t0 = 0.0
    for i, a in enumerate(actions):
        plan = _plan(a, cur, _pose(gl[i], (3, 7, 8), "--goal"), _pose(fl[i], (7,), "--frame"), step, None,
                     keep_speed, g)
        part = _run(plan, g)
        end = np.concatenate([part["pos"][-1], part["quat"][-1],
                              [part["jaw"][-1]] if np.isfinite(part["jaw"][-1]) else []])
        part["t"] = part["t"] + t0
        t0 = float(part["t"][-1])
        if i > 0:
            part = {k: v[1:] for k, v in part.items()}
        part["label"] = a.label  # type: ignore[assignment]
        parts.append(part)
        cur = end
    return _frame_df(actions[0].arm, "+".join(a.name for a in actions), parts)


def rollout_file(library: str | os.PathLike[str], output: str | os.PathLike[str], action: str | None = None,
                 sequence: Sequence[str] | None = None, start: Sequence[float] | None = None,
                 goal: Sequence[float] | None = None, frame: Sequence[float] | None = None,
                 dt: float | None = None, duration: float | None = None, keep_speed: bool = False) -> pd.DataFrame:
    """``surg rollout``: read a library, roll out an action or a chained sequence, write a demonstrations table."""
    from surgcli.library import read_library
    from surgcli.schema import new_metadata, write_table

    if (action is None) == (not sequence):
        raise UsageError("give exactly one of --action NAME or --sequence A,B,C")
    if duration is not None and keep_speed:
        raise UsageError("--duration and --keep-speed are exclusive")
    lib = read_library(library)
    gains = Gains.from_dict(lib.dmp)
    names = [action] if action is not None else list(sequence or [])
    acts = [lib.get(n, str(library)) for n in names]
    if action is not None:
        df = rollout(acts[0], start, goal, frame, dt, duration, keep_speed, gains)
    else:
        if goal is not None:
            raise UsageError("--goal applies to a single --action; chain with the library's rollout_sequence "
                             "for per-action goals")
        if duration is not None:
            raise UsageError("--duration applies to a single --action")
        df = rollout_sequence(acts, start, frame, None, dt, keep_speed, gains)
    arm = acts[0].arm
    t = df["t"].to_numpy()
    rate = float(1.0 / np.median(np.diff(t))) if len(t) > 1 else None
    meta = new_metadata("demonstrations",
                        source={"format": "surgcli-rollout", "library": str(library), "actions": names},
                        rate_hz=rate,
                        arms={arm: {"name": arm, "frame": "world (the library's base frame)",
                                    "units": {"position": "m", "velocity": "m/s", "angular_velocity": "rad/s",
                                              "jaw": "rad"}}},
                        demos={str(df["demo"].iloc[0]): {"actions": names}})
    write_table(df, meta, output)
    return df
