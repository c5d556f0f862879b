"""Per-frame features of a demonstration for the learned gesture segmenter.

Each arm contributes 16 numbers per frame: the tool-tip position ``x y z``
(m), the rotation as the first two columns of its rotation matrix (the
continuous 6D representation of Zhou et al., CVPR 2019, from ``qx qy qz qw``),
the linear velocity ``vx vy vz`` (m/s), the angular velocity ``wx wy wz``
(rad/s) and the gripper angle ``jaw`` (rad). The model runs at a lower rate
than the table: :func:`pool` averages blocks of ``stride`` frames and
:func:`unpool` gives every frame of a block the block's output, so there is
one label per input frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from surgcli.errors import DataError
from surgcli.kinematics import matrix_from_quat

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: Named sets of arms whose features the model reads.
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "psm": ("psml", "psmr"),
    "psm+mtm": ("psml", "psmr", "mtml", "mtmr"),
}
_POS = ("x", "y", "z")
_QUAT = ("qx", "qy", "qz", "qw")
_VEL = ("vx", "vy", "vz", "wx", "wy", "wz")
_ROT6 = ("r11", "r21", "r31", "r12", "r22", "r32")


def table_columns(arms: Sequence[str]) -> list[str]:
    """Columns of the demonstrations table that the features of ``arms`` need."""
    return [f"{a}_{c}" for a in arms for c in (*_POS, *_QUAT, *_VEL, "jaw")]


def feature_names(arms: Sequence[str]) -> list[str]:
    """Names of the feature columns, 16 per arm, in the order of :func:`demo_features`."""
    return [f"{a}_{c}" for a in arms for c in (*_POS, *_ROT6, *_VEL, "jaw")]


def check_columns(columns: Sequence[str], arms: Sequence[str], source: str = "demonstrations table") -> None:
    """Raise :class:`DataError` naming the first missing column of ``arms``' features."""
    have = set(columns)
    missing = [c for c in table_columns(arms) if c not in have]
    if missing:
        raise DataError(f"{source}: the model needs columns {', '.join(missing[:4])}"
                        f"{' …' if len(missing) > 4 else ''} ({len(missing)} missing), which the table lacks")


def demo_features(df_demo: pd.DataFrame, arms: Sequence[str]) -> np.ndarray:
    """Features of one demo's rows.

    Parameters
    ----------
    df_demo : DataFrame
        Rows of one demo, in frame order, with the columns of :func:`table_columns`.
    arms : sequence of str
        Arms whose features are taken (``psml``, ``psmr`` …).

    Returns
    -------
    ndarray of float32, shape (n, 16 * len(arms))
        NaNs (a frame an arm has no value for) are replaced by the nearest valid
        value of the same column, or 0 where a column has none.
    """
    raw = df_demo[table_columns(arms)].to_numpy(np.float64)  # one selection: 14 columns per arm
    blocks = []
    for i in range(len(arms)):
        a = raw[:, 14 * i:14 * (i + 1)]
        q = a[:, 3:7]
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        ok = np.isfinite(norm[:, 0]) & (norm[:, 0] > 0)
        q = np.where(ok[:, None], q / np.where(ok[:, None], norm, 1.0), [0.0, 0.0, 0.0, 1.0])
        r = matrix_from_quat(q)
        rot6 = np.concatenate([r[:, :, 0], r[:, :, 1]], axis=1)
        rot6[~ok] = np.nan
        blocks.extend([a[:, 0:3], rot6, a[:, 7:14]])
    x = np.concatenate(blocks, axis=1) if blocks else np.zeros((len(df_demo), 0))
    return _fill_nan(x).astype(np.float32)


def _fill_nan(x: np.ndarray) -> np.ndarray:
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    x = x.copy()
    n = len(x)
    for j in np.flatnonzero(bad.any(axis=0)):
        good = np.flatnonzero(~bad[:, j])
        if len(good) == 0:
            x[:, j] = 0.0
            continue
        idx = np.searchsorted(good, np.arange(n)).clip(0, len(good) - 1)
        prev = good[(idx - 1).clip(0)]
        nxt = good[idx]
        pick = np.where(np.abs(np.arange(n) - prev) <= np.abs(nxt - np.arange(n)), prev, nxt)
        x[bad[:, j], j] = x[pick[bad[:, j]], j]
    return x


def table_rate(t: np.ndarray, default: float) -> float:
    """Frame rate (Hz) of one demo's times ``t`` (s) from their median step.

    ``default`` when there are fewer than 2 frames or the times do not increase.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return default
    dt = float(np.median(np.diff(t)))
    return 1.0 / dt if dt > 0 else default


def pool(x: np.ndarray, stride: int) -> np.ndarray:
    """Means over consecutive blocks of ``stride`` rows (the last block may be shorter).

    Parameters
    ----------
    x : ndarray, shape (n, d)
    stride : int

    Returns
    -------
    ndarray, shape (ceil(n / stride), d)
    """
    n = len(x)
    m = -(-n // stride)
    pad = m * stride - n
    if pad:
        x = np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])
    return x.reshape(m, stride, -1).mean(axis=1, dtype=np.float64).astype(x.dtype)


def pool_labels(y: np.ndarray, stride: int) -> np.ndarray:
    """The label of the middle frame of each block of ``stride`` frames (``y``: int codes, -1 = none)."""
    n = len(y)
    centre = np.minimum(np.arange(0, n, stride) + stride // 2, n - 1)
    return y[centre]


def unpool(p: np.ndarray, stride: int, n: int) -> np.ndarray:
    """Every one of ``n`` frames takes the row of its block: ``(m, c)`` → ``(n, c)``."""
    return np.repeat(p, stride, axis=0)[:n]
