"""Demonstrations as LeRobot datasets (layouts v2.1 and v3.0), written and read without LeRobot.

``export_lerobot`` turns a demonstrations table (and optionally its segments and
its frames table) into a LeRobot dataset folder; ``read_lerobot`` reads one back
and checks it. The export always re-reads what it wrote with ``read_lerobot``
before the output folder appears, so a dataset that would not load never
leaves the temporary folder.

Layouts (as LeRobot's ``CODEBASE_VERSION`` defines them)::

    v2.1  meta/info.json  meta/episodes.jsonl  meta/tasks.jsonl  meta/episodes_stats.jsonl
          data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet
          videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4
    v3.0  meta/info.json  meta/tasks.parquet  meta/stats.json
          meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet
          data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet
          videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4

Segments become a per-frame ``subtask_index`` with ``meta/subtasks.jsonl``
(v2.1) or ``meta/subtasks.parquet`` (v3.0). Everything LeRobot has no place for
(units, rotation representation, pose frames, what was resampled or dropped)
is under the ``surgcli`` key of ``meta/info.json``; ``docs/lerobot.md`` has the
details.
"""

from __future__ import annotations

import fnmatch
import json
import logging
import math
import os
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from surgcli.errors import DataError, UsageError

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import pyarrow as pa

    from surgcli.schema import Table

log = logging.getLogger("surgcli")

#: LeRobot's tolerance on timestamps (``tolerance_s``), s.
TOLERANCE_S = 1e-4
VERSIONS = {"2.1": "v2.1", "3.0": "v3.0"}
DEFAULT_CHUNK_SIZE = 1000
DEFAULT_DATA_FILE_SIZE_IN_MB = 100
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 500
DEFAULT_KEYFRAME_INTERVAL = 2
DEFAULT_TASK = "demonstration"
#: Subtask text of frames that no segment covers.
UNLABELLED = "(no segment)"
VIDEO_CODECS = {"h264": "libx264", "av1": "libsvtav1", "hevc": "libx265"}

V21_DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
V21_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
V30_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
V30_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
V30_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"

STATE_KEY = "observation.state"
ACTION_KEY = "action"
STANDARD = ("timestamp", "frame_index", "episode_index", "index", "task_index")
_SCALAR_DTYPES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
                  "index": "int64", "task_index": "int64", "subtask_index": "int64",
                  "next.reward": "float32", "next.done": "bool"}
_ROBOT_TYPES = {"jigsaws": "davinci", "dvrk-bag": "dvrk", "dvrk-csv": "dvrk", "dvrk-mcap": "dvrk"}
_POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw", "jaw")
_QUAT = ("qx", "qy", "qz", "qw")


# --- column selection ----------------------------------------------------------

@dataclass
class ActionPlan:
    """Where each action dimension comes from.

    ``kind`` per dimension is ``column`` (a recorded column, e.g. a setpoint),
    ``next`` (the next frame's value of state dimension ``ref``) or ``delta``
    (next minus current of state dimension(s) ``ref``; quaternions as a
    rotation vector).
    """

    mode: str
    names: list[str]
    sources: list[dict[str, Any]]


def _expand(spec: str, columns: Sequence[str], option: str) -> list[str]:
    out: list[str] = []
    for token in (s.strip() for s in spec.split(",")):
        if not token:
            continue
        hits = [c for c in columns if fnmatch.fnmatchcase(c, token)] if any(ch in token for ch in "*?[") \
            else ([token] if token in columns else [])
        if not hits:
            raise UsageError(f"{option}: no column matches {token!r}; columns are "
                             f"{', '.join(list(columns)[:16])}{' …' if len(columns) > 16 else ''}")
        out.extend(h for h in hits if h not in out)
    if not out:
        raise UsageError(f"{option}: expected comma-separated column names, got {spec!r}")
    return out


def _numeric(df: pd.DataFrame, cols: Sequence[str], option: str) -> None:
    for c in cols:
        if df[c].dtype.kind not in "fiub":
            raise UsageError(f"{option}: column {c!r} is {df[c].dtype}, expected numbers")


def default_state(columns: Sequence[str]) -> tuple[list[str], str]:
    """Default state columns and the kind of data they come from.

    RLDS-style tables (``state_0`` …) give their own state; tables with arms
    give each arm's measured position, quaternion and jaw, in arm order.

    Returns
    -------
    columns : list of str
    kind : str
        ``"rlds"`` or ``"arms"``.
    """
    from surgcli.schema import arms

    rlds = sorted((c for c in columns if c.startswith("state_") and c[6:].isdigit()), key=lambda c: int(c[6:]))
    if rlds:
        return rlds, "rlds"
    present = set(columns)
    out = [f"{a}_{f}" for a in arms(columns) for f in _POSE_FIELDS if f"{a}_{f}" in present]
    if not out:
        raise UsageError("no state columns: the table has neither state_0 … nor arm poses ({arm}_x …); "
                         "give --state COLUMNS")
    return out, "arms"


def plan_action(df: pd.DataFrame, state: list[str], action: str | None, state_kind: str,
                present: Collection[str] | None = None) -> ActionPlan:
    """Decide the action vector (see :class:`ActionPlan`).

    Parameters
    ----------
    df : DataFrame
        The table, or a chunk of it (for its columns and their types).
    action : str or None
        ``None`` (default: the table's ``action_k`` columns where it has them
        (RLDS); else the setpoint where recorded, the next state elsewhere),
        ``setpoint``, ``next-state``, ``delta`` or comma-separated columns.
    present : collection of str, optional
        The columns with at least one value in the whole table (default: in ``df``).
    """
    cols = list(df.columns)

    def recorded(c: str) -> bool:
        return c in present if present is not None else bool(df[c].notna().any())

    if action is None:
        acts = sorted((c for c in cols if c.startswith("action_") and c[7:].isdigit()), key=lambda c: int(c[7:]))
        if acts:  # a policy dataset (RLDS) brings its own actions
            return ActionPlan("columns", acts, [{"name": c, "from": c} for c in acts])
        if state_kind == "rlds":
            action = "next-state"
    if action in (None, "setpoint"):
        names: list[str] = []
        sources: list[dict[str, Any]] = []
        for i, c in enumerate(state):
            sp = _setpoint_of(c)
            if sp is not None and sp in df.columns and recorded(sp):
                names.append(sp)
                sources.append({"name": sp, "from": sp})
            elif action == "setpoint":
                raise UsageError(f"--action setpoint: no setpoint column for state {c!r} "
                                 f"(expected {sp or 'an {arm}_sp_* column'}); use --action next-state")
            else:
                names.append(c)
                sources.append({"name": c, "from": f"next {c}", "ref": i})
        mode = "setpoint" if all("ref" not in s for s in sources) else (
            "next-state" if all("ref" in s for s in sources) else "setpoint+next-state")
        return ActionPlan(mode, names, sources)
    if action == "next-state":
        return ActionPlan("next-state", list(state),
                          [{"name": c, "from": f"next {c}", "ref": i} for i, c in enumerate(state)])
    if action == "delta":
        names, sources = [], []
        done: set[int] = set()
        groups = {g[0]: g for g in _quat_groups(state)}
        for i, c in enumerate(state):
            if i in done:
                continue
            if i in groups:
                idx = groups[i]
                prefix = c[:-2]
                for ax in "xyz":
                    names.append(f"{prefix}dr{ax}")
                sources.append({"name": f"{prefix}drx..{prefix}drz",
                                "from": f"rotation vector of q(t+1) q(t)^-1 of {', '.join(state[j] for j in idx)}",
                                "ref": list(idx), "rotvec": True})
                done.update(idx)
            else:
                arm_field = c.rsplit("_", 1)
                nm = f"{arm_field[0]}_d{arm_field[1]}" if len(arm_field) == 2 else f"d{c}"
                names.append(nm)
                sources.append({"name": nm, "from": f"{c}(t+1) - {c}(t)", "ref": i})
        return ActionPlan("delta", names, sources)
    acts = _expand(action, cols, "--action")
    _numeric(df, acts, "--action")
    return ActionPlan("columns", acts, [{"name": c, "from": c} for c in acts])


def _setpoint_of(column: str) -> str | None:
    from surgcli.schema import arm_of_column

    af = arm_of_column(column)
    if af is None or af[1].startswith("sp_"):
        return None
    arm, fld = af
    return f"{arm}_sp_{fld}"


def _quat_groups(columns: Sequence[str]) -> list[tuple[int, int, int, int]]:
    """Positions of ``…qx, …qy, …qz, …qw`` quadruples (same prefix) in ``columns``."""
    pos = {c: i for i, c in enumerate(columns)}
    out = []
    for c in pos:
        if c.endswith("qx"):
            p = c[:-2]
            q = [pos.get(p + k) for k in _QUAT]
            if all(v is not None for v in q):
                out.append(tuple(q))  # type: ignore[arg-type]
    return out  # type: ignore[return-value]


def _units(name: str, meta: dict[str, Any]) -> str:
    from surgcli.schema import ARM_FIELDS, arm_of_column

    af = arm_of_column(name)
    if af is None:
        if name.startswith(("state_", "action_")):
            return "as recorded by the source"
        return "as in the source column"
    arm, fld = af
    fld = fld[3:] if fld.startswith("sp_") else fld
    if fld in ARM_FIELDS:
        return ARM_FIELDS[fld]
    if fld.startswith("j"):
        return "rad (prismatic joints m)"
    return "?"


# --- per-episode arrays --------------------------------------------------------

@dataclass
class Episode:
    """One demo as it goes into the dataset (all arrays have one row per exported frame).

    Attributes
    ----------
    src_t : ndarray, shape (n,), s
        The source-clock time each exported frame stands for.
    nearest : ndarray of int, shape (n,)
        Row (within the demo) nearest in time to each exported frame.
    state, action : ndarray, shape (n, k)
    """

    demo: str
    n_src: int
    t0: float
    stamp_ns0: int | None
    src_t: np.ndarray
    nearest: np.ndarray
    state: np.ndarray
    action: np.ndarray
    extra: dict[str, np.ndarray]
    tasks: np.ndarray
    subtasks: np.ndarray | None
    max_deviation_s: float
    resampled: bool = False

    @property
    def length(self) -> int:
        return len(self.src_t)


def regular_clock(t: np.ndarray, fps: float) -> tuple[float, str | None]:
    """Check that ``t`` runs ``t[0] + k / fps`` within :data:`TOLERANCE_S`.

    Returns
    -------
    max_deviation : float, s
    problem : str or None
        A description of the worst gap when the clock is not regular.
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0, None
    k = np.arange(len(t))
    dev = (t - t[0]) - k / fps
    worst = float(np.max(np.abs(dev)))
    if worst <= TOLERANCE_S:
        return worst, None
    dt = np.diff(t)
    g = int(np.argmax(np.abs(dt - 1.0 / fps)))
    if abs(dt[g] - 1.0 / fps) > TOLERANCE_S:
        return worst, (f"worst gap {dt[g] * 1e3:.3f} ms between rows {g} and {g + 1} "
                       f"(t {t[g]:.6f} -> {t[g + 1]:.6f} s; expected {1e3 / fps:.3f} ms at {fps:g} Hz)")
    r = int(np.argmax(np.abs(dev)))
    return worst, (f"the clock drifts: row {r} is at {t[r] - t[0]:.6f} s, {dev[r] * 1e3:+.3f} ms from "
                   f"frame_index/fps at {fps:g} Hz (worst gap {float(np.max(np.abs(dt - 1.0 / fps))) * 1e3:.3f} ms "
                   f"off the period)")


def resample_columns(t_src: np.ndarray, values: dict[str, np.ndarray], t_dst: np.ndarray) -> dict[str, np.ndarray]:
    """Resample float columns at new times: slerp for quaternion quadruples, linear for the rest.

    Parameters
    ----------
    t_src : ndarray, shape (n,), s, strictly increasing
    values : dict of name -> ndarray, shape (n,)
        Quadruples ``…qx, …qy, …qz, …qw`` with a common prefix are slerped.
    t_dst : ndarray, shape (m,), s, within ``[t_src[0], t_src[-1]]``

    Returns
    -------
    dict of name -> ndarray, shape (m,)
    """
    from surgcli.kinematics import interp_linear, slerp

    names = list(values)
    out: dict[str, np.ndarray] = {}
    in_quat: set[str] = set()
    for g in _quat_groups(names):
        qn = [names[i] for i in g]
        q = np.column_stack([values[c] for c in qn]).astype(float)
        ok = np.isfinite(q).all(axis=1)
        if ok.all():
            r = slerp(t_src, q, t_dst)
        else:  # slerp where both neighbours are known, NaN elsewhere
            r = np.full((len(t_dst), 4), np.nan)
            if ok.sum() >= 1:
                r = slerp(t_src[ok], q[ok], t_dst)
                lin = interp_linear(t_src, ok.astype(float), t_dst)[:, 0]
                r[lin < 1.0 - 1e-12] = np.nan
        for j, c in enumerate(qn):
            out[c] = r[:, j]
        in_quat.update(qn)
    rest = [c for c in names if c not in in_quat]
    if rest:
        v = np.column_stack([np.asarray(values[c], dtype=float) for c in rest])
        r = interp_linear(t_src, v, t_dst)
        for j, c in enumerate(rest):
            out[c] = r[:, j]
    return {c: out[c] for c in names}


def nearest_rows(t_src: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Index of the sample of ``t_src`` nearest to each of ``t_dst`` (ties to the earlier one)."""
    i = np.clip(np.searchsorted(t_src, t_dst), 1, max(len(t_src) - 1, 1))
    if len(t_src) == 1:
        return np.zeros(len(t_dst), dtype=np.int64)
    left = t_src[i - 1]
    right = t_src[i]
    return np.where(np.abs(t_dst - left) <= np.abs(right - t_dst), i - 1, i).astype(np.int64)


def _regular_grid(t: np.ndarray, fps: float) -> np.ndarray:
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-6)) + 1
    return t[0] + np.arange(n) / fps


def build_episode(df: pd.DataFrame, demo: str, state: list[str], plan: ActionPlan, fps: float,
                  resample: bool, task_of_demo: str, seg_rows: np.ndarray | None,
                  extra_cols: dict[str, str], source: object, episode_index: int = 0) -> Episode:
    """The arrays of one demo on the dataset clock (a plain function over one demo's rows).

    Parameters
    ----------
    df : DataFrame
        The demo's rows of the demonstrations table.
    seg_rows : ndarray of object, shape (len(df),), optional
        Subtask text of each source row (from the segments).
    extra_cols : dict
        LeRobot feature name -> source column (``next.reward`` …).

    Raises
    ------
    DataError
        An irregular clock without ``resample``, or a null state/action value.
    """
    t = df["t"].to_numpy(dtype=float)
    if resample and regular_clock(t, fps)[1] is None:
        resample = False  # already on the requested clock: keep the samples as they are
    if resample:
        grid = _regular_grid(t, fps)
        near = nearest_rows(t, grid)
        needed = list(dict.fromkeys(state + [s["from"] for s in plan.sources if "ref" not in s]))
        vals = resample_columns(t, {c: df[c].to_numpy(dtype=float) for c in needed}, grid)
        max_dev = 0.0
    else:
        max_dev, problem = regular_clock(t, fps)
        if problem is not None:
            raise DataError(f"{source}: episode {episode_index} (demo {demo!r}) is not regular within "
                            f"{TOLERANCE_S:g} s: {problem}; give --fps to resample it "
                            f"(e.g. --fps {max(1, round(fps))})")
        grid = t
        near = np.arange(len(t), dtype=np.int64)
        needed = list(dict.fromkeys(state + [s["from"] for s in plan.sources if "ref" not in s]))
        vals = {c: df[c].to_numpy(dtype=float) for c in needed}
    st = np.column_stack([vals[c] for c in state]) if state else np.zeros((len(grid), 0))

    def finite(name: str, m: np.ndarray, cols: list[str]) -> None:
        bad = np.argwhere(~np.isfinite(m))
        if bad.size:
            r, c = (int(x) for x in bad[0])
            row = int(near[r])
            raise DataError(f"{source}: demo {demo!r} row {row} (frame {int(df['frame'].iloc[row])}): "
                            f"{name} column {cols[c]!r} is {m[r, c]} (expected a finite number); "
                            f"choose other columns with --state/--action")

    finite(STATE_KEY, st, state)
    act = _action_matrix(st, vals, plan)
    finite(ACTION_KEY, act, plan.names)
    if "instruction" in df.columns:
        ins = df["instruction"].to_numpy(dtype=object)[near]
        tasks = np.array([s if isinstance(s, str) and s else task_of_demo for s in ins], dtype=object)
    else:
        tasks = np.full(len(grid), task_of_demo, dtype=object)
    extra: dict[str, np.ndarray] = {}
    for feat, col in extra_cols.items():
        v = df[col].to_numpy()[near]
        extra[feat] = v.astype(bool) if _SCALAR_DTYPES[feat] == "bool" else v.astype(np.float32)
    stamp0 = int(df["stamp_ns"].iloc[0]) if "stamp_ns" in df.columns and df["stamp_ns"].notna().iloc[0] else None
    return Episode(demo=demo, n_src=len(df), t0=float(t[0]), stamp_ns0=stamp0, src_t=grid, nearest=near,
                   state=st, action=act, extra=extra, tasks=tasks,
                   subtasks=None if seg_rows is None else seg_rows[near], max_deviation_s=max_dev,
                   resampled=resample)


def _action_matrix(st: np.ndarray, vals: dict[str, np.ndarray], plan: ActionPlan) -> np.ndarray:
    n = len(st)
    out = []
    nxt = np.vstack([st[1:], st[-1:]]) if n else st
    for s in plan.sources:
        if "ref" not in s:
            out.append(vals[s["from"]][:, None])
        elif s.get("rotvec"):
            from scipy.spatial.transform import Rotation

            idx = s["ref"]
            q0 = st[:, idx]
            q1 = nxt[:, idx]
            rv = (Rotation.from_quat(q1) * Rotation.from_quat(q0).inv()).as_rotvec() if n else np.zeros((0, 3))
            out.append(rv)
        elif plan.mode == "delta":
            i = s["ref"]
            out.append((nxt[:, i] - st[:, i])[:, None])
        else:
            out.append(nxt[:, s["ref"]][:, None])
    return np.hstack(out) if out else np.zeros((n, 0))


# --- statistics ----------------------------------------------------------------

def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """min, max, mean, std (population) and count of ``values`` along axis 0.

    Parameters
    ----------
    values : ndarray, shape (n,) or (n, k)
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    return {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0),
            "count": np.array([len(v)])}


def merge_stats(a: dict[str, np.ndarray] | None, b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Combine two :func:`feature_stats` results (Chan et al.'s parallel variance)."""
    if a is None:
        return {k: np.array(v, copy=True) for k, v in b.items()}
    na, nb = float(a["count"][0]), float(b["count"][0])
    n = na + nb
    mean = (a["mean"] * na + b["mean"] * nb) / n
    var = (a["std"] ** 2 * na + b["std"] ** 2 * nb + (a["mean"] - mean) ** 2 * na + (b["mean"] - mean) ** 2 * nb) / n
    return {"min": np.minimum(a["min"], b["min"]), "max": np.maximum(a["max"], b["max"]), "mean": mean,
            "std": np.sqrt(np.maximum(var, 0.0)), "count": np.array([int(n)])}


class ImageStats:
    """Per-channel statistics of RGB frames, values scaled to [0, 1], shape (3, 1, 1) as LeRobot stores them."""

    def __init__(self) -> None:
        self.n = 0
        self.sum = np.zeros(3)
        self.sumsq = np.zeros(3)
        self.min = np.full(3, np.inf)
        self.max = np.full(3, -np.inf)
        self.frames = 0

    def add(self, rgb: np.ndarray) -> None:
        """Add one frame, shape (h, w, 3), uint8."""
        import cv2

        npx = rgb.shape[0] * rgb.shape[1]
        mean, std = cv2.meanStdDev(rgb)
        mean = mean.reshape(3)
        std = std.reshape(3)
        self.n += npx
        self.sum += mean * npx
        self.sumsq += (std ** 2 + mean ** 2) * npx
        for c, ch in enumerate(cv2.split(rgb)):
            lo, hi, _, _ = cv2.minMaxLoc(ch)
            self.min[c] = min(self.min[c], lo)
            self.max[c] = max(self.max[c], hi)
        self.frames += 1

    def result(self) -> dict[str, np.ndarray]:
        mean = self.sum / self.n
        var = np.maximum(self.sumsq / self.n - mean ** 2, 0.0)
        shape = (3, 1, 1)
        return {"min": (self.min / 255.0).reshape(shape), "max": (self.max / 255.0).reshape(shape),
                "mean": (mean / 255.0).reshape(shape), "std": (np.sqrt(var) / 255.0).reshape(shape),
                "count": np.array([self.frames])}


def _stats_json(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
    return {k: {s: np.asarray(v).tolist() for s, v in st.items()} for k, st in stats.items()}


# --- video ---------------------------------------------------------------------

class FrameReader:
    """Read frames of a frames table: image files, or frames of video files by index (RGB uint8)."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self._caps: dict[str, Any] = {}
        self._pos: dict[str, int] = {}

    def _path(self, p: str) -> str:
        """Absolute paths as they are; relative ones from the frames table's folder, else the current one."""
        q = Path(p)
        if q.is_absolute():
            return str(q)
        beside = self.base / q
        return str(beside if beside.exists() or not q.exists() else q)

    def read(self, path: Any, index: int | None, where: str) -> np.ndarray:
        """One frame as RGB, shape (h, w, 3): ``path`` is an image file, a video (with ``index``) or encoded bytes."""
        import cv2

        if isinstance(path, (bytes, bytearray, memoryview)):
            img = cv2.imdecode(np.frombuffer(bytes(path), dtype=np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                raise DataError(f"{where}: cannot decode the image bytes")
            return np.ascontiguousarray(img[:, :, ::-1])
        if path is None or (isinstance(path, float) and path != path) or path == "":
            raise DataError(f"{where}: no image (null)")
        p = self._path(str(path))
        if index is None or index < 0:
            img = cv2.imread(p, cv2.IMREAD_COLOR)
            if img is None:
                raise DataError(f"{where}: cannot read image {p}")
            return np.ascontiguousarray(img[:, :, ::-1])
        cap = self._caps.get(p)
        if cap is None:
            if not os.path.exists(p):
                raise DataError(f"{where}: no such video {p}")
            cap = cv2.VideoCapture(p)
            if not cap.isOpened():
                raise DataError(f"{where}: cannot open video {p}")
            self._caps[p] = cap
            self._pos[p] = 0
        pos = self._pos[p]
        if index < pos or index > pos + 64:
            cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            pos = index
        while pos < index:
            cap.grab()
            pos += 1
        ok, img = cap.read()
        if not ok:
            raise DataError(f"{where}: video {p} has no frame {index}")
        self._pos[p] = index + 1
        return np.ascontiguousarray(img[:, :, ::-1])

    def close(self) -> None:
        for cap in self._caps.values():
            cap.release()
        self._caps.clear()


class VideoWriter:
    """An MP4 file written with PyAV, frame ``k`` at ``k / fps`` s."""

    def __init__(self, path: Path, fps: float, width: int, height: int, codec: str, keyframe_interval: int) -> None:
        try:
            import av
        except ImportError:
            raise UsageError("--frames needs PyAV: pip install 'surgcli[video]'") from None
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.container: Any = av.open(str(path), "w")
        rate = Fraction(fps).limit_denominator(10000)
        stream: Any = self.container.add_stream(VIDEO_CODECS[codec], rate=rate)
        stream.width = width
        stream.height = height
        stream.pix_fmt = "yuv420p"
        self.stream = stream
        opts: dict[str, Any] = {"g": str(keyframe_interval)}
        if codec == "h264":
            opts.update({"preset": "veryfast", "crf": "23", "bf": "0", "sc_threshold": "0"})
        elif codec == "av1":
            opts.update({"preset": "10", "crf": "30"})
        self.stream.options = opts
        self.frames = 0
        self._av = av

    def add(self, rgb: np.ndarray) -> None:
        f = self._av.VideoFrame.from_ndarray(rgb, format="rgb24")
        f.pts = self.frames
        for p in self.stream.encode(f):
            self.container.mux(p)
        self.frames += 1

    def size_mb(self) -> float:
        try:
            return os.path.getsize(self.path) / 1024 ** 2
        except OSError:
            return 0.0

    def close(self) -> None:
        for p in self.stream.encode():
            self.container.mux(p)
        self.container.close()


def video_packet_times(path: Path) -> tuple[np.ndarray, int, int]:
    """Presentation times (s, sorted) of the packets of the first video stream of ``path``, and its width, height."""
    import av

    with av.open(str(path)) as c:
        v: Any = c.streams.video[0]
        tb = float(v.time_base)
        pts = [p.pts for p in c.demux(v) if p.pts is not None and p.size]
        size = (int(v.codec_context.width), int(v.codec_context.height))
    return np.sort(np.asarray(pts, dtype=float) * tb), size[0], size[1]


def _video_info(width: int, height: int, fps: float, codec: str) -> dict[str, Any]:
    return {"video.height": height, "video.width": width, "video.codec": codec, "video.pix_fmt": "yuv420p",
            "video.is_depth_map": False, "video.fps": float(fps), "video.channels": 3, "has_audio": False}


@dataclass
class _VideoPlan:
    key: str
    column: str
    index_column: str | None
    source: str = "frames"  # or "table": image_<name> columns of the demonstrations table


def _video_sources(frames: pd.DataFrame) -> list[_VideoPlan]:
    out = []
    for side in ("left", "right"):
        col = frames[side]
        if col.isna().all() or (col.astype(str) == "").all():
            continue
        idx = f"{side}_index" if f"{side}_index" in frames.columns else None
        out.append(_VideoPlan(f"observation.images.{side}", side, idx))
    if not out:
        raise DataError("frames table: columns 'left' and 'right' are both empty")
    return out


def episode_frames(frames_demo: pd.DataFrame, ep: Episode, fps: float) -> tuple[np.ndarray, dict[str, Any]]:
    """Rows of a demo's frames table to use for each exported frame (nearest in time).

    Returns
    -------
    rows : ndarray of int, shape (n,)
    report : dict
        ``max_offset_s``, ``dropped`` (frames never used), ``repeated`` (used twice or more).
    """
    ft = frames_demo["t"].to_numpy(dtype=float)
    rows = nearest_rows(ft, ep.src_t)
    off = np.abs(ft[rows] - ep.src_t)
    used = np.bincount(rows, minlength=len(ft))
    return rows, {"max_offset_s": float(off.max()) if len(off) else 0.0,
                  "dropped": int(np.count_nonzero(used == 0)),
                  "repeated": int(np.count_nonzero(used > 1)),
                  "beyond_half_period": int(np.count_nonzero(off > 0.5 / fps + 1e-9))}


# --- writing -------------------------------------------------------------------

@dataclass
class ExportReport:
    """What :func:`export_lerobot` wrote."""

    path: Path
    version: str
    episodes: int
    frames: int
    fps: float
    tasks: int
    subtasks: int
    video_keys: list[str]
    resampled: bool

    def describe(self) -> str:
        vid = f", video {', '.join(self.video_keys)}" if self.video_keys else ""
        sub = f", {self.subtasks} subtasks" if self.subtasks else ""
        rs = " (resampled)" if self.resampled else ""
        return (f"{self.path}: LeRobot {self.version} dataset, {self.episodes} episodes, {self.frames} frames at "
                f"{self.fps:g} Hz{rs}, {self.tasks} tasks{sub}{vid}")


def _fixed_list(m: np.ndarray) -> pa.Array:
    import pyarrow as pa

    m = np.ascontiguousarray(m, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(m.reshape(-1)), m.shape[1])


def _episode_table(ep: Episode, episode_index: int, index0: int, fps: float, task_idx: np.ndarray,
                   sub_idx: np.ndarray | None) -> pa.Table:
    import pyarrow as pa

    n = ep.length
    fi = np.arange(n, dtype=np.int64)
    cols: dict[str, pa.Array] = {STATE_KEY: _fixed_list(ep.state), ACTION_KEY: _fixed_list(ep.action)}
    for k, v in ep.extra.items():
        cols[k] = pa.array(v)
    cols["timestamp"] = pa.array((fi / fps).astype(np.float32))
    cols["frame_index"] = pa.array(fi)
    cols["episode_index"] = pa.array(np.full(n, episode_index, dtype=np.int64))
    cols["index"] = pa.array(np.arange(index0, index0 + n, dtype=np.int64))
    cols["task_index"] = pa.array(task_idx.astype(np.int64))
    if sub_idx is not None:
        cols["subtask_index"] = pa.array(sub_idx.astype(np.int64))
    return pa.table(cols)


def _table_stats(tbl: pa.Table) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for name in tbl.column_names:
        col = tbl.column(name).combine_chunks()
        if name in (STATE_KEY, ACTION_KEY):
            v = col.values.to_numpy().reshape(len(col), -1)
        else:
            v = col.to_numpy(zero_copy_only=False).astype(np.float64)
        out[name] = feature_stats(v)
    return out


class _RollingFiles:
    """chunk/file indices of v3.0 files that roll over at a size limit."""

    def __init__(self, limit_mb: float, chunks_size: int) -> None:
        self.limit = limit_mb
        self.chunks_size = chunks_size
        self.chunk = 0
        self.file = 0
        self.size_mb = 0.0
        self.count = 0

    def place(self, size_mb: float) -> tuple[int, int, bool]:
        """Where the next item of ``size_mb`` goes, and whether it opens a new file."""
        new = self.count == 0
        if self.count > 0 and self.size_mb + size_mb >= self.limit:
            self.file += 1
            if self.file >= self.chunks_size:
                self.chunk += 1
                self.file = 0
            self.size_mb = 0.0
            self.count = 0
            new = True
        self.size_mb += size_mb
        self.count += 1
        return self.chunk, self.file, new


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=4, ensure_ascii=False) + "\n", encoding="utf-8")


def _write_jsonl(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        for r in rows:
            fh.write(json.dumps(r, ensure_ascii=False) + "\n")


def _write_index_table(path: Path, texts: list[str], index_name: str, column: str) -> None:
    import pandas as pd

    df = pd.DataFrame({column: np.arange(len(texts), dtype=np.int64)},
                      index=pd.Index(texts, dtype=object, name=index_name))
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(path)


def _normalise_version(version: str) -> str:
    v = str(version).lower().removeprefix("lerobot-").removeprefix("v")
    if v not in VERSIONS:
        raise UsageError(f"--format: expected lerobot-v2.1 or lerobot-v3.0, got {version!r}")
    return VERSIONS[v]


def _load(source: Any, kind: str) -> Table:
    from surgcli.schema import Table, read_table

    if isinstance(source, Table):
        if source.kind != kind:
            raise UsageError(f"expected a {kind} table, got {source.kind}")
        return source
    if str(source) == "-":
        return read_table("-", kind=kind)
    p = Path(source)
    if not p.exists():
        raise UsageError(f"{p}: no such file")
    return read_table(p, kind=kind)


def _check_output(output: Path) -> None:
    if str(output) == "-":
        raise UsageError("-o -: a LeRobot dataset is a folder and cannot go to standard output; give -o DIR")
    if output.exists():
        if not output.is_dir():
            raise UsageError(f"{output}: exists and is a file; a LeRobot dataset is a folder")
        if any(output.iterdir()) and not (output / "meta" / "info.json").is_file():
            raise UsageError(f"{output}: exists and is not a LeRobot dataset; remove it or choose another -o")


class _DemoChunks:
    """A demonstrations table as chunks of whole demos, read again on each pass (a path), or one table."""

    def __init__(self, source: Any) -> None:
        from surgcli.schema import Table

        self.table: Table | None = None
        self.path: Path | None = None
        if isinstance(source, Table) or str(source) == "-":
            self.table = _load(source, "demonstrations")
            self.meta = self.table.meta
        else:
            self.path = Path(source)
            if not self.path.exists():
                raise UsageError(f"{self.path}: no such file")

    def chunks(self, select: Callable[[str], bool] | None = None) -> Iterator[pd.DataFrame]:
        from surgcli.schema import iter_chunks

        if self.table is not None:
            yield self.table.df
            return
        assert self.path is not None
        for chunk in iter_chunks(self.path, kind="demonstrations", select=select):
            self.meta = chunk.meta
            yield chunk.df

    def demos(self) -> Iterator[tuple[str, pd.DataFrame]]:
        """``(demo, rows)`` in table order."""
        for df in self.chunks():
            groups = df.groupby("demo", sort=False).indices
            for d in dict.fromkeys(df["demo"].to_numpy().tolist()):
                yield str(d), df.iloc[groups[d]]


def _demo_chunks(source: Any) -> tuple[_DemoChunks, pd.DataFrame]:
    """The chunks of ``source`` and its first chunk (checked, with its metadata)."""
    c = _DemoChunks(source)
    return c, next(c.chunks())


@dataclass
class _Scan:
    rows: int
    demos: list[str]
    present: set[str]  # columns with at least one value
    complete: set[str]  # columns with no null
    dts: np.ndarray  # time steps within demos, s (only when asked)


def _scan(chunks: _DemoChunks, columns: Sequence[str], flags: Sequence[str], need_dt: bool) -> _Scan:
    """One pass over the ``demo, frame, t`` and the given columns of every chunk."""
    want = set(columns) | set(flags)
    rows = 0
    demos: list[str] = []
    present: set[str] = set()
    incomplete: set[str] = set()
    dts: list[np.ndarray] = []
    for df in chunks.chunks(select=lambda c: c in want):
        rows += len(df)
        demos.extend(str(d) for d in dict.fromkeys(df["demo"].to_numpy().tolist()))
        for c in want:
            if c in df.columns:
                nn = df[c].notna()
                if nn.any():
                    present.add(c)
                if not nn.all():
                    incomplete.add(c)
        if need_dt:
            for idx in df.groupby("demo", sort=False).indices.values():
                if len(idx) > 1:
                    dts.append(np.diff(df["t"].to_numpy(dtype=float)[idx]))
    return _Scan(rows, demos, present, set(flags) - incomplete,
                 np.concatenate(dts) if dts else np.zeros(0))


def _detect_fps(dts: np.ndarray, meta: dict[str, Any]) -> float:
    """The table's rate: its ``rate_hz``, else the median of its time steps ``dts`` (s), rounded when whole."""
    rate = meta.get("rate_hz")
    if rate:
        return float(rate)
    if not len(dts):
        raise UsageError("cannot tell the frame rate of one-sample demos; give --fps")
    est = 1.0 / float(np.median(dts))
    r = round(est)
    return float(r) if r > 0 and abs(est - r) <= 1e-3 * est else float(f"{est:.6g}")


def _segment_rows(segments: pd.DataFrame, demo: str, frames: np.ndarray, label_text: dict[str, str],
                  source: object) -> np.ndarray:
    """Per-frame subtask text of one demo from its rows of the segments table (``segments``)."""
    seg = segments.sort_values("start")
    out = np.full(len(frames), UNLABELLED, dtype=object)
    covered = np.zeros(len(frames), dtype=bool)
    for s, e, lab in zip(seg["start"].to_numpy(), seg["stop"].to_numpy(), seg["label"].astype(str), strict=True):
        m = (frames >= s) & (frames < e)
        if (covered & m).any():
            raise DataError(f"{source}: demo {demo!r}: segment {lab!r} [{s}, {e}) overlaps another "
                            f"(per-arm segments?); give one arm's segments to --segments")
        covered |= m
        out[m] = label_text.get(lab, lab)
    return out


def export_lerobot(source: Any, output: str | os.PathLike[str], version: str, segments: Any = None,
                   frames: Any = None, fps: float | None = None, state: str | Sequence[str] | None = None,
                   action: str | None = None, robot_type: str | None = None,
                   keyframe_interval: int | None = None, *, codec: str = "h264",
                   on_episode: Callable[[Iterable[Any], int], Iterable[Any]] | None = None,
                   chunks_size: int = DEFAULT_CHUNK_SIZE,
                   data_files_size_in_mb: float = DEFAULT_DATA_FILE_SIZE_IN_MB,
                   video_files_size_in_mb: float = DEFAULT_VIDEO_FILE_SIZE_IN_MB) -> ExportReport:
    """Write a demonstrations table as a LeRobot dataset folder (``surg export --format lerobot-v…``).

    Parameters
    ----------
    source : path or Table
        A demonstrations table.
    output : path
        The dataset folder; written to a temporary folder beside it and renamed
        once it has passed the self-check (an existing dataset there is replaced).
    version : str
        ``"2.1"`` or ``"3.0"`` (also ``v2.1``, ``lerobot-v3.0``).
    segments : path or Table, optional
        Segments table: a per-frame ``subtask_index`` and a subtasks table.
        JIGSAWS gesture labels get their names as text.
    frames : path or Table, optional
        Frames table (stereo or mono video): ``observation.images.left|right``
        MP4 videos, nearest frame in time to each exported frame. Needs PyAV.
    fps : float, optional
        Resample every episode onto this rate (slerp for quaternions, linear
        for the rest, nearest row for labels, tasks and video). Without it the
        episodes must already be regular within 1e-4 s.
    state : str or sequence of str, optional
        State columns (comma-separated; ``*`` patterns allowed). Default: RLDS
        ``state_k``, else each arm's measured position, quaternion and jaw.
    action : str, optional
        ``setpoint``, ``next-state``, ``delta`` or columns. Default: RLDS
        ``action_k``, else the setpoint where recorded and the next state elsewhere.
    robot_type : str, optional
        ``robot_type`` of ``meta/info.json``; default from the source format.
    keyframe_interval : int, optional
        Video GOP size, frames (default 2, dense keyframes for random access).
    codec : str
        ``h264`` (default), ``av1`` or ``hevc``.
    chunks_size, data_files_size_in_mb, video_files_size_in_mb
        LeRobot's file limits (files per chunk folder; v3.0 file sizes, MB).
    on_episode : callable, optional
        ``on_episode(items, total)`` wraps the iterator over episodes (the CLI's
        progress bar).

    Returns
    -------
    ExportReport

    Raises
    ------
    DataError
        An irregular episode without ``fps`` (naming the episode and the worst
        gap), null state or action values, a demo with no video frames, or a
        failed self-check. No output is left behind.
    UsageError
        Bad options or an output path that is not a dataset folder.
    """
    from surgcli import __version__
    from surgcli.io import atomic_directory

    ver = _normalise_version(version)
    out = Path(output)
    _check_output(out)
    if fps is not None and not (fps > 0 and math.isfinite(fps)):
        raise UsageError(f"--fps: expected a positive rate in Hz, got {fps}")
    if keyframe_interval is not None and keyframe_interval < 1:
        raise UsageError(f"--keyframe-interval: expected a positive number of frames, got {keyframe_interval}")
    if codec not in VIDEO_CODECS:
        raise UsageError(f"codec: expected one of {', '.join(VIDEO_CODECS)}, got {codec!r}")
    if chunks_size < 1 or data_files_size_in_mb <= 0 or video_files_size_in_mb <= 0:
        raise UsageError("chunks_size and file size limits must be positive")
    gop = keyframe_interval or DEFAULT_KEYFRAME_INTERVAL

    src_name = source if not hasattr(source, "df") else "<table>"
    chunks, df = _demo_chunks(source)  # df: the first chunk (a chunk of whole demos)
    meta = chunks.meta
    cols = list(df.columns)
    if state is None:
        state_cols, state_kind = default_state(cols)
    else:
        spec = state if isinstance(state, str) else ",".join(state)
        state_cols, state_kind = _expand(spec, cols, "--state"), "columns"
        _numeric(df, state_cols, "--state")
    # what the whole table decides (setpoints present, reward and done flags, the rate), from a
    # first pass over only those columns: memory holds a chunk, not the table
    setpoints = [sp for sp in map(_setpoint_of, state_cols) if sp is not None and sp in cols]
    flags = [c for c in ("reward", "is_terminal") if c in cols]
    scan = _scan(chunks, setpoints, flags, need_dt=fps is None and not meta.get("rate_hz"))
    if scan.rows == 0:
        raise DataError(f"{src_name}: the demonstrations table has no rows")
    plan = plan_action(df, state_cols, action, state_kind, present=scan.present)
    order = scan.demos
    resample = fps is not None
    rate = float(fps) if fps is not None else _detect_fps(scan.dts, meta)
    fmt = (meta.get("source") or {}).get("format")

    seg_df = None
    label_text: dict[str, str] = {}
    if segments is not None:
        seg_df = _load(segments, "segments").df
        unknown = sorted(set(seg_df["demo"].astype(str)) - set(map(str, order)))
        if unknown:
            log.warning(f"--segments: {len(unknown)} demo(s) not in the demonstrations ignored: "
                        f"{', '.join(unknown[:5])}")
        if fmt == "jigsaws" or set(seg_df["label"].astype(str)) <= set(_gestures()):
            label_text = dict(_gestures())
    frames_tbl = None
    video_plans: list[_VideoPlan] = []
    frames_base = Path(".")
    if frames is not None:
        ft = _load(frames, "frames")
        frames_tbl = ft.df
        video_plans = _video_sources(frames_tbl)
        frames_base = Path(frames).resolve().parent if not hasattr(frames, "df") else Path(".")
        try:
            import av  # noqa: F401
        except ImportError:
            raise UsageError("--frames needs PyAV: pip install 'surgcli[video]'") from None

    table_base = Path(source).resolve().parent if not hasattr(source, "df") else Path(".")
    for c in cols:
        if c.startswith("image_") and len(c) > 6:
            key = f"observation.images.{c[6:]}"
            if any(v.key == key for v in video_plans):
                raise UsageError(f"--frames: {key} comes from both the frames table and column {c!r}")
            video_plans.append(_VideoPlan(key, c, None, "table"))
    if any(v.source == "table" for v in video_plans):
        try:
            import av  # noqa: F401
        except ImportError:
            raise UsageError(f"columns {', '.join(v.column for v in video_plans if v.source == 'table')} "
                             "hold images; writing them as video needs PyAV: pip install 'surgcli[video]'") from None

    extra_cols = {}
    if "reward" in scan.complete:
        extra_cols["next.reward"] = "reward"
    if "is_terminal" in scan.complete:
        extra_cols["next.done"] = "is_terminal"

    demos_meta = meta.get("demos") or {}
    rt = robot_type if robot_type is not None else (meta.get("robot_type") or _ROBOT_TYPES.get(fmt or ""))

    # rows of each demo, found once (not a comparison over the table per demo)
    no_rows = np.zeros(0, dtype=np.int64)
    seg_of = seg_df.groupby(seg_df["demo"].astype(str), sort=False).indices if seg_df is not None else {}
    frames_of = frames_tbl.groupby(frames_tbl["demo"].astype(str), sort=False).indices \
        if frames_tbl is not None else {}
    with atomic_directory(out) as tmp:
        writer = _Writer(tmp, ver, rate, chunks_size, data_files_size_in_mb, video_files_size_in_mb,
                         video_plans, codec, gop, frames_base, table_base)
        try:
            items: Iterable[Any] = enumerate(chunks.demos())
            if on_episode is not None:
                items = on_episode(items, len(order))
            for e, (demo, ddf) in items:
                dm = demos_meta.get(demo) or {}
                task_of_demo = str(dm.get("task") or DEFAULT_TASK)
                seg_rows = None
                if seg_df is not None:
                    seg_rows = _segment_rows(seg_df.iloc[seg_of.get(demo, no_rows)], demo, ddf["frame"].to_numpy(),
                                             label_text, segments)
                ep = build_episode(ddf, demo, state_cols, plan, rate, resample, task_of_demo, seg_rows,
                                   extra_cols, src_name, e)
                fdemo = None
                if frames_tbl is not None:
                    fdemo = frames_tbl.iloc[frames_of.get(demo, no_rows)].sort_values("t")
                    if len(fdemo) == 0:
                        raise DataError(f"{frames}: no frames for demo {demo!r} (every episode needs its video)")
                writer.add(e, ep, fdemo, ddf)
            features = _features(state_cols, plan, extra_cols, seg_df is not None)
            provenance: dict[str, Any] = {
                "surgcli_version": __version__,
                "schema_version": meta.get("schema_version"),
                "source": {"table": str(src_name), **(meta.get("source") or {})},
                "segments": None if segments is None else str(segments if not hasattr(segments, "df") else "<table>"),
                "frames": None if frames is None else str(frames if not hasattr(frames, "df") else "<table>"),
                "state": {"columns": state_cols, "default": state is None, "kind": state_kind,
                          "units": [_units(c, meta) for c in state_cols]},
                "action": {"mode": plan.mode, "names": plan.names, "sources": [
                    {k: v for k, v in s.items() if k in ("name", "from")} for s in plan.sources],
                    "units": [_units(c, meta) if plan.mode != "delta" else _delta_unit(c) for c in plan.names],
                    "last_frame": ("next-state actions of the last frame of each episode repeat its state"
                                   if plan.mode in ("next-state", "setpoint+next-state")
                                   else "delta actions of the last frame are zero" if plan.mode == "delta"
                                   else None)},
                "conventions": _conventions(meta, state_cols),
                "timing": {"fps": rate, "resampled": any("resampled_from" in r for r in writer.episode_records),
                           "fps_option": fps,
                           "method": ({"quaternions": "slerp (surgcli.kinematics.slerp)", "other": "linear",
                                       "labels, tasks, flags, video": "nearest sample in time"}
                                      if resample else None),
                           "tolerance_s": TOLERANCE_S,
                           "timestamp": "frame_index / fps; t of the source = t0 + timestamp"},
                "episodes": writer.episode_records,
                "tasks": {"from": "instruction column" if "instruction" in cols else "demo metadata 'task'",
                          "default": DEFAULT_TASK},
                "subtasks": None if seg_df is None else {
                    "unlabelled": UNLABELLED, "text": "JIGSAWS gesture names" if label_text else "segment labels",
                    "labels": writer.subtask_labels(label_text),
                    "table": "meta/subtasks.jsonl" if ver == "v2.1" else "meta/subtasks.parquet"},
                "video": writer.video_report(),
            }
            writer.finish(features, rt, provenance)
        finally:
            writer.close()
        try:
            read_lerobot(tmp, check=True)
        except DataError as exc:
            raise DataError(f"{out}: self-check of the written dataset failed: {exc}") from None
        report = ExportReport(path=out, version=ver, episodes=len(order), frames=writer.total_frames, fps=rate,
                              tasks=len(writer.tasks), subtasks=len(writer.subtasks) if seg_df is not None else 0,
                              video_keys=[v.key for v in video_plans],
                              resampled=bool(provenance["timing"]["resampled"]))
    log.info(report.describe())
    return report


def _gestures() -> dict[str, str]:
    from surgcli.formats.jigsaws import GESTURES

    return dict(GESTURES)


def _delta_unit(name: str) -> str:
    if "_dr" in name:
        return "rad (rotation vector, base frame)"
    if name.endswith(("_dx", "_dy", "_dz")):
        return "m"
    if name.endswith("_djaw"):
        return "rad"
    return "per frame, as the state"


def _conventions(meta: dict[str, Any], state_cols: list[str]) -> dict[str, Any]:
    from surgcli.schema import arm_of_column

    arms_meta = meta.get("arms") or {}
    used = list(dict.fromkeys(a[0] for a in (arm_of_column(c) for c in state_cols) if a is not None))
    return {
        "units": {"position": "m", "quaternion": "1 (unit)", "jaw": "rad", "joints": "rad (prismatic m)",
                  "time": "s"},
        "rotation": "unit quaternion qx, qy, qz, qw (scalar last, as SciPy), sign-continuous within an episode",
        "pose_frames": {a: (arms_meta.get(a) or {}).get("frame", "not stated by the source") for a in used},
        "arm_names": {a: (arms_meta.get(a) or {}).get("name", a) for a in used},
        "float": "state and action are float32 (the source is float64)",
    }


def _features(state_cols: list[str], plan: ActionPlan, extra_cols: dict[str, str],
              subtasks: bool) -> dict[str, Any]:
    feats: dict[str, Any] = {
        STATE_KEY: {"dtype": "float32", "shape": [len(state_cols)], "names": list(state_cols)},
        ACTION_KEY: {"dtype": "float32", "shape": [len(plan.names)], "names": list(plan.names)},
    }
    for k in extra_cols:
        feats[k] = {"dtype": _SCALAR_DTYPES[k], "shape": [1], "names": None}
    for k in STANDARD:
        feats[k] = {"dtype": _SCALAR_DTYPES[k], "shape": [1], "names": None}
    if subtasks:
        feats["subtask_index"] = {"dtype": "int64", "shape": [1], "names": None}
    return feats


class _Writer:
    """Writes episodes one at a time in the layout of ``version``."""

    def __init__(self, root: Path, version: str, fps: float, chunks_size: int, data_mb: float, video_mb: float,
                 video_plans: list[_VideoPlan], codec: str, gop: int, frames_base: Path,
                 table_base: Path | None = None) -> None:
        self.root = root
        self.version = version
        self.fps = fps
        self.chunks_size = chunks_size
        self.data_mb = data_mb
        self.video_mb = video_mb
        self.video_plans = video_plans
        self.codec = codec
        self.gop = gop
        self.reader = FrameReader(frames_base)
        self.table_reader = FrameReader(table_base or Path("."))
        self.tasks: dict[str, int] = {}
        self.subtasks: dict[str, int] = {}
        self.total_frames = 0
        self.stats: dict[str, dict[str, np.ndarray] | None] = {}
        self.episode_rows: list[dict[str, Any]] = []
        self.episode_stats: list[dict[str, Any]] = []
        self.episode_records: list[dict[str, Any]] = []
        self._data = _RollingFiles(data_mb, chunks_size)
        self._pq: Any = None
        self._pq_schema: Any = None
        self._videos: dict[str, VideoWriter | None] = {v.key: None for v in video_plans}
        self._vroll = {v.key: _RollingFiles(video_mb, chunks_size) for v in video_plans}
        self._vshape: dict[str, tuple[int, int]] = {}
        self._vreport: dict[str, dict[str, Any]] = {
            v.key: {"dropped": 0, "repeated": 0, "max_offset_s": 0.0, "beyond_half_period": 0,
                    "source_column": v.column, "source": "frames table" if v.source == "frames"
                    else "demonstrations table"} for v in video_plans}
        self._seen_labels: dict[str, None] = {}

    @staticmethod
    def _index(table: dict[str, int], texts: np.ndarray) -> np.ndarray:
        """Indices of ``texts`` in ``table``, adding new texts in order of first appearance."""
        uniq, first, inv = np.unique(texts.astype(str), return_index=True, return_inverse=True)
        for j in np.argsort(first):
            table.setdefault(str(uniq[j]), len(table))
        return np.array([table[str(u)] for u in uniq], dtype=np.int64)[inv]

    def add(self, e: int, ep: Episode, frames_demo: pd.DataFrame | None, demo_df: pd.DataFrame | None = None) -> None:
        import pyarrow.parquet as pq

        fi = np.arange(ep.length)
        drift = np.abs((fi / self.fps).astype(np.float32).astype(np.float64) - fi / self.fps)
        if ep.length and drift.max() > TOLERANCE_S:
            first = int(np.argmax(drift > TOLERANCE_S))
            raise DataError(f"episode {e} (demo {ep.demo!r}) lasts {(ep.length - 1) / self.fps:.1f} s: from frame "
                            f"{first} ({first / self.fps:.1f} s) on, LeRobot's float32 timestamps cannot hold "
                            f"frame_index/fps "
                            f"within {TOLERANCE_S:g} s; split the demo into shorter ones")
        task_idx = self._index(self.tasks, ep.tasks)
        sub_idx = self._index(self.subtasks, ep.subtasks) if ep.subtasks is not None else None
        tbl = _episode_table(ep, e, self.total_frames, self.fps, task_idx, sub_idx)
        st = _table_stats(tbl)
        ep_tasks = list(dict.fromkeys(ep.tasks.astype(str).tolist()))
        row: dict[str, Any] = {"episode_index": e, "tasks": ep_tasks, "length": ep.length}
        if self.version == "v2.1":
            chunk = e // self.chunks_size
            path = self.root / V21_DATA_PATH.format(episode_chunk=chunk, episode_index=e)
            path.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(tbl, path)
        else:
            size = tbl.nbytes / 1024 ** 2
            chunk, file, new = self._data.place(size)
            if new:
                if self._pq is not None:
                    self._pq.close()
                path = self.root / V30_DATA_PATH.format(chunk_index=chunk, file_index=file)
                path.parent.mkdir(parents=True, exist_ok=True)
                self._pq = pq.ParquetWriter(path, tbl.schema)
            self._pq.write_table(tbl)
            row.update({"data/chunk_index": chunk, "data/file_index": file,
                        "dataset_from_index": self.total_frames,
                        "dataset_to_index": self.total_frames + ep.length})
        for vp in self.video_plans:
            src = frames_demo if vp.source == "frames" else demo_df
            if src is not None:
                row.update(self._add_video(e, ep, src, vp, st))
        for k, v in st.items():
            self.stats[k] = merge_stats(self.stats.get(k), v)
        self.episode_stats.append({"episode_index": e, "stats": _stats_json(st)})
        if self.version == "v3.0":
            for k, v in st.items():
                for s, a in v.items():
                    row[f"stats/{k}/{s}"] = np.asarray(a).tolist()
        self.episode_rows.append(row)
        rec: dict[str, Any] = {"episode_index": e, "demo": ep.demo, "source_rows": ep.n_src,
                               "frames": ep.length, "t0": ep.t0, "max_clock_deviation_s": ep.max_deviation_s}
        if ep.stamp_ns0 is not None:
            rec["stamp_ns0"] = ep.stamp_ns0
        if ep.resampled:
            rec["resampled_from"] = ep.n_src
        self.episode_records.append(rec)
        self.total_frames += ep.length

    def _add_video(self, e: int, ep: Episode, fdemo: pd.DataFrame, vp: _VideoPlan,
                   st: dict[str, dict[str, np.ndarray]]) -> dict[str, Any]:
        if vp.source == "table":
            rows = ep.nearest
            tt = fdemo["t"].to_numpy(dtype=float)
            off = np.abs(tt[rows] - ep.src_t)
            used = np.bincount(rows, minlength=len(tt))
            rep = {"max_offset_s": float(off.max()) if len(off) else 0.0,
                   "dropped": int(np.count_nonzero(used == 0)), "repeated": int(np.count_nonzero(used > 1)),
                   "beyond_half_period": int(np.count_nonzero(off > 0.5 / self.fps + 1e-9))}
            reader = self.table_reader
            where = f"demonstrations, demo {ep.demo!r}, column {vp.column!r}"
        else:
            rows, rep = episode_frames(fdemo, ep, self.fps)
            reader = self.reader
            where = f"frames table, demo {ep.demo!r}, column {vp.column!r}"
        r = self._vreport[vp.key]
        r["dropped"] = int(r["dropped"]) + rep["dropped"]
        r["repeated"] = int(r["repeated"]) + rep["repeated"]
        r["beyond_half_period"] = int(r["beyond_half_period"]) + rep["beyond_half_period"]
        r["max_offset_s"] = max(float(r["max_offset_s"]), rep["max_offset_s"])
        paths = fdemo[vp.column].to_numpy(dtype=object)
        idx = fdemo[vp.index_column].to_numpy() if vp.index_column else None
        istats = ImageStats()
        first = reader.read(paths[rows[0]], None if idx is None else int(idx[rows[0]]), f"{where}, row {rows[0]}")
        h, w = first.shape[:2]
        if vp.key in self._vshape and self._vshape[vp.key] != (h, w):
            raise DataError(f"{where}: frames are {w}x{h}, earlier episodes' are "
                            f"{self._vshape[vp.key][1]}x{self._vshape[vp.key][0]} (one size per camera)")
        self._vshape[vp.key] = (h, w)
        if self.version == "v2.1":
            chunk = e // self.chunks_size
            vw = VideoWriter(self.root / V21_VIDEO_PATH.format(episode_chunk=chunk, video_key=vp.key,
                                                               episode_index=e),
                             self.fps, w + (w % 2), h + (h % 2), self.codec, self.gop)
            meta: dict[str, Any] = {}
            start = 0
        else:
            cur = self._videos[vp.key]
            roll = self._vroll[vp.key]
            est = 0.0  # this episode's size, from the bytes per frame of the file so far
            if cur is not None:
                roll.size_mb = cur.size_mb()
                est = roll.size_mb / max(cur.frames, 1) * ep.length
            chunk, file, new = roll.place(est)
            if new:
                if cur is not None:
                    cur.close()
                cur = VideoWriter(self.root / V30_VIDEO_PATH.format(video_key=vp.key, chunk_index=chunk,
                                                                    file_index=file),
                                  self.fps, w + (w % 2), h + (h % 2), self.codec, self.gop)
                self._videos[vp.key] = cur
            vw = cur  # type: ignore[assignment]
            start = vw.frames
            meta = {f"videos/{vp.key}/chunk_index": chunk, f"videos/{vp.key}/file_index": file,
                    f"videos/{vp.key}/from_timestamp": start / self.fps,
                    f"videos/{vp.key}/to_timestamp": (start + ep.length) / self.fps}
        prev = -1
        img = first
        for k, rrow in enumerate(rows):
            if k > 0 and rrow != prev:
                img = reader.read(paths[rrow], None if idx is None else int(idx[rrow]), f"{where}, row {rrow}")
                if img.shape[:2] != (h, w):
                    raise DataError(f"{where}: frame {int(fdemo['frame'].iloc[rrow])} is "
                                    f"{img.shape[1]}x{img.shape[0]}, expected {w}x{h}")
            prev = rrow
            istats.add(img)
            if w % 2 or h % 2:
                img = np.pad(img, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
            vw.add(img)
        if self.version == "v2.1":
            vw.close()
        st[vp.key] = istats.result()
        return meta

    def subtask_labels(self, label_text: dict[str, str]) -> list[dict[str, Any]]:
        inv = {v: k for k, v in label_text.items()}
        return [{"subtask_index": i, "subtask": s, "label": inv.get(s, s)}
                for s, i in sorted(self.subtasks.items(), key=lambda kv: kv[1])]

    def video_report(self) -> dict[str, Any] | None:
        if not self.video_plans:
            return None
        return {"channel_order": "RGB (decoded BGR frames converted)", "codec": self.codec,
                "keyframe_interval": self.gop, "pix_fmt": "yuv420p",
                "frame_choice": "the frames-table row nearest in time to each exported frame",
                "padded_to_even_size": any(h % 2 or w % 2 for h, w in self._vshape.values()),
                "keys": self._vreport}

    def finish(self, features: dict[str, Any], robot_type: str | None, provenance: dict[str, Any]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        for vp in self.video_plans:
            h, w = self._vshape[vp.key]
            h, w = h + h % 2, w + w % 2  # the encoded size (4:2:0 needs even sizes)
            features[vp.key] = {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                                "info": _video_info(w, h, self.fps, self.codec)}
            self._vreport[vp.key]["source_size"] = list(self._vshape[vp.key])
        if self._pq is not None:
            self._pq.close()
            self._pq = None
        for k, vw in self._videos.items():
            if vw is not None:
                vw.close()
                self._videos[k] = None
        n_ep = len(self.episode_rows)
        fps_out: float | int = int(self.fps) if float(self.fps).is_integer() else self.fps
        tasks = [t for t, _ in sorted(self.tasks.items(), key=lambda kv: kv[1])]
        subtasks = [t for t, _ in sorted(self.subtasks.items(), key=lambda kv: kv[1])]
        stats = _stats_json({k: v for k, v in self.stats.items() if v is not None})
        meta_dir = self.root / "meta"
        if self.version == "v2.1":
            info: dict[str, Any] = {
                "codebase_version": "v2.1", "robot_type": robot_type, "total_episodes": n_ep,
                "total_frames": self.total_frames, "total_tasks": len(tasks),
                "total_videos": n_ep * len(self.video_plans),
                "total_chunks": max(1, math.ceil(n_ep / self.chunks_size)), "chunks_size": self.chunks_size,
                "fps": fps_out, "splits": {"train": f"0:{n_ep}"}, "data_path": V21_DATA_PATH,
                "video_path": V21_VIDEO_PATH if self.video_plans else None, "features": features}
            _write_jsonl(meta_dir / "episodes.jsonl", self.episode_rows)
            _write_jsonl(meta_dir / "tasks.jsonl", [{"task_index": i, "task": t} for i, t in enumerate(tasks)])
            _write_jsonl(meta_dir / "episodes_stats.jsonl", self.episode_stats)
            if provenance.get("subtasks") is not None:
                _write_jsonl(meta_dir / "subtasks.jsonl",
                             [{"subtask_index": i, "subtask": t} for i, t in enumerate(subtasks)])
        else:
            info = {
                "codebase_version": "v3.0", "robot_type": robot_type, "total_episodes": n_ep,
                "total_frames": self.total_frames, "total_tasks": len(tasks), "chunks_size": self.chunks_size,
                "data_files_size_in_mb": self.data_mb, "video_files_size_in_mb": self.video_mb,
                "fps": fps_out, "splits": {"train": f"0:{n_ep}"}, "data_path": V30_DATA_PATH,
                "video_path": V30_VIDEO_PATH if self.video_plans else None, "features": features}
            _write_index_table(meta_dir / "tasks.parquet", tasks, "task", "task_index")
            if provenance.get("subtasks") is not None:
                _write_index_table(meta_dir / "subtasks.parquet", subtasks, "subtask", "subtask_index")
            _write_json(meta_dir / "stats.json", stats)
            roll = _RollingFiles(self.data_mb, self.chunks_size)
            placed: dict[tuple[int, int], list[dict[str, Any]]] = {}
            for r in self.episode_rows:
                size = len(json.dumps(r)) / 1024 ** 2
                c, f, _ = roll.place(size)
                r["meta/episodes/chunk_index"] = c
                r["meta/episodes/file_index"] = f
                placed.setdefault((c, f), []).append(r)
            for (c, f), rows in placed.items():
                path = self.root / V30_EPISODES_PATH.format(chunk_index=c, file_index=f)
                path.parent.mkdir(parents=True, exist_ok=True)
                pq.write_table(pa.Table.from_pylist(rows), path)
        info["surgcli"] = provenance
        _write_json(meta_dir / "info.json", info)

    def close(self) -> None:
        if self._pq is not None:
            self._pq.close()
            self._pq = None
        for k, vw in self._videos.items():
            if vw is not None:
                try:
                    vw.close()
                except Exception:  # noqa: BLE001 - already failing; the folder is discarded
                    pass
                self._videos[k] = None
        self.reader.close()
        self.table_reader.close()


# --- reading and checking ------------------------------------------------------

@dataclass
class LeRobotData:
    """A LeRobot dataset read back (v2.1 or v3.0).

    Attributes
    ----------
    data : pyarrow.Table
        Every frame, in ``index`` order.
    episodes : list of dict
        One row per episode, in ``episode_index`` order, with
        ``dataset_from_index``/``dataset_to_index`` for both versions.
    """

    root: Path
    version: str
    info: dict[str, Any]
    tasks: list[str]
    subtasks: list[str] | None
    episodes: list[dict[str, Any]]
    data: pa.Table
    stats: dict[str, Any]
    episodes_stats: dict[int, dict[str, Any]]

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    def column(self, name: str) -> np.ndarray:
        """A data column as numpy; vector features as shape (n, k)."""
        col = self.data.column(name).combine_chunks()
        import pyarrow as pa

        if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
            return col.flatten().to_numpy().reshape(len(col), -1)
        return col.to_numpy(zero_copy_only=False)

    def episode(self, e: int) -> slice:
        ep = self.episodes[e]
        return slice(int(ep["dataset_from_index"]), int(ep["dataset_to_index"]))

    @property
    def video_keys(self) -> list[str]:
        return [k for k, f in self.info["features"].items() if f.get("dtype") == "video"]

    def video_path(self, e: int, key: str) -> Path:
        ep = self.episodes[e]
        if self.version == "v2.1":
            rel = self.info["video_path"].format(episode_chunk=e // int(self.info["chunks_size"]), video_key=key,
                                                 episode_index=e)
        else:
            rel = self.info["video_path"].format(video_key=key, chunk_index=int(ep[f"videos/{key}/chunk_index"]),
                                                 file_index=int(ep[f"videos/{key}/file_index"]))
        return self.root / rel

    def video_window(self, e: int, key: str) -> tuple[float, float]:
        """(from, to) seconds of episode ``e`` within its video file."""
        if self.version == "v2.1":
            return 0.0, self.episodes[e]["length"] / self.fps
        ep = self.episodes[e]
        return float(ep[f"videos/{key}/from_timestamp"]), float(ep[f"videos/{key}/to_timestamp"])

    def read_frames(self, e: int, key: str) -> np.ndarray:
        """Decoded RGB frames of episode ``e`` from camera ``key``, shape (length, h, w, 3), uint8."""
        import av

        t0, _ = self.video_window(e, key)
        n = int(self.episodes[e]["length"])
        out = []
        with av.open(str(self.video_path(e, key))) as c:
            fr: Any
            for fr in c.decode(video=0):
                ts = float(fr.pts * fr.time_base)
                if ts < t0 - TOLERANCE_S:
                    continue
                out.append(fr.to_ndarray(format="rgb24"))
                if len(out) == n:
                    break
        return np.stack(out) if out else np.zeros((0, 0, 0, 3), np.uint8)


_V21_INFO = ("codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "total_videos",
             "total_chunks", "chunks_size", "fps", "splits", "data_path", "video_path", "features")
_V30_INFO = ("codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
             "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path",
             "features")
_V30_EPISODE_COLUMNS = ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                        "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
                        "meta/episodes/file_index")


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise DataError(f"{path}: missing")
    rows = []
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise DataError(f"{path}:{i}: not a JSON object") from None
    return rows


def _read_index_table(path: Path, column: str) -> list[str]:
    import pandas as pd

    if not path.is_file():
        raise DataError(f"{path}: missing")
    df = pd.read_parquet(path)
    if column not in df.columns:
        raise DataError(f"{path}: no column {column!r}")
    idx = df[column].to_numpy()
    if not np.array_equal(np.sort(idx), np.arange(len(df))):
        raise DataError(f"{path}: {column} is not 0..{len(df) - 1}")
    texts = [str(s) for s in df.index]
    return [texts[i] for i in np.argsort(idx)]


def _aggregate_json_stats(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    """Dataset statistics from per-episode ones (how LeRobot v2.1 derives them)."""
    acc: dict[str, dict[str, np.ndarray] | None] = {}
    for est in per_episode:
        for k, v in est.items():
            acc[k] = merge_stats(acc.get(k), {s: np.asarray(a, dtype=np.float64) for s, a in v.items()})
    return _stats_json({k: v for k, v in acc.items() if v is not None})


def read_lerobot(path: str | os.PathLike[str], check: bool = True) -> LeRobotData:
    """Read a LeRobot dataset folder (v2.1 or v3.0) written by surgcli or by LeRobot.

    Parameters
    ----------
    path : path
        The dataset folder (holding ``meta/info.json``).
    check : bool
        Also verify it (:func:`check_lerobot`).

    Raises
    ------
    DataError
        A missing or malformed file, or (with ``check``) a failed check.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(path)
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise DataError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DataError(f"{info_path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    ver = info.get("codebase_version")
    if ver not in ("v2.1", "v3.0"):
        raise DataError(f"{info_path}: codebase_version {ver!r}; expected v2.1 or v3.0")
    required = _V21_INFO if ver == "v2.1" else _V30_INFO
    for k in required:
        if k not in info:
            raise DataError(f"{info_path}: no {k!r} (required in {ver})")
    meta = root / "meta"
    subtasks: list[str] | None = None
    episodes_stats: dict[int, dict[str, Any]] = {}
    if ver == "v2.1":
        episodes = _read_jsonl(meta / "episodes.jsonl")
        episodes.sort(key=lambda r: r.get("episode_index", -1))
        trows = _read_jsonl(meta / "tasks.jsonl")
        trows.sort(key=lambda r: r.get("task_index", -1))
        if [r.get("task_index") for r in trows] != list(range(len(trows))):
            raise DataError(f"{meta / 'tasks.jsonl'}: task_index is not 0..{len(trows) - 1}")
        tasks = [str(r["task"]) for r in trows]
        if (meta / "subtasks.jsonl").is_file():
            srows = sorted(_read_jsonl(meta / "subtasks.jsonl"), key=lambda r: r.get("subtask_index", -1))
            subtasks = [str(r["subtask"]) for r in srows]
        for r in _read_jsonl(meta / "episodes_stats.jsonl"):
            episodes_stats[int(r["episode_index"])] = r["stats"]
        start = 0
        tables = []
        for r in episodes:
            e = int(r["episode_index"])
            r["dataset_from_index"] = start
            r["dataset_to_index"] = start + int(r["length"])
            start += int(r["length"])
            p = root / info["data_path"].format(episode_chunk=e // int(info["chunks_size"]), episode_index=e)
            if not p.is_file():
                raise DataError(f"{p}: missing (episode {e})")
            t = pq.read_table(p)
            r["_rows_in_file"] = t.num_rows
            tables.append(t)
        stats = _aggregate_json_stats(list(episodes_stats.values()))
    else:
        tasks = _read_index_table(meta / "tasks.parquet", "task_index")
        if (meta / "subtasks.parquet").is_file():
            subtasks = _read_index_table(meta / "subtasks.parquet", "subtask_index")
        ep_files = sorted((meta / "episodes").glob("chunk-*/file-*.parquet"))
        if not ep_files:
            raise DataError(f"{meta / 'episodes'}: no episode metadata files")
        ep_tbl = pa.concat_tables([pq.read_table(f) for f in ep_files], promote_options="default")
        for c in _V30_EPISODE_COLUMNS:
            if c not in ep_tbl.column_names:
                raise DataError(f"{meta / 'episodes'}: no column {c!r} (required in v3.0)")
        episodes = ep_tbl.to_pylist()
        episodes.sort(key=lambda r: r["episode_index"])
        for r in episodes:
            est: dict[str, dict[str, Any]] = {}
            for k, v in r.items():
                if k.startswith("stats/"):
                    feat, _, stat = k[6:].rpartition("/")
                    est.setdefault(feat, {})[stat] = v
            episodes_stats[int(r["episode_index"])] = est
        files = sorted({(int(r["data/chunk_index"]), int(r["data/file_index"])) for r in episodes})
        tables = []
        for ci, fi in files:
            p = root / info["data_path"].format(chunk_index=ci, file_index=fi)
            if not p.is_file():
                raise DataError(f"{p}: missing (named by meta/episodes)")
            tables.append(pq.read_table(p))
        stats_path = meta / "stats.json"
        if not stats_path.is_file():
            raise DataError(f"{stats_path}: missing")
        stats = json.loads(stats_path.read_text())
    data = pa.concat_tables(tables) if tables else pa.table({})
    if "index" in data.column_names and data.num_rows:
        order = np.argsort(data.column("index").to_numpy(), kind="stable")
        if not np.array_equal(order, np.arange(len(order))):
            data = data.take(pa.array(order))
    out = LeRobotData(root=root, version=ver, info=info, tasks=tasks, subtasks=subtasks, episodes=episodes,
                      data=data, stats=stats, episodes_stats=episodes_stats)
    if check:
        check_lerobot(out)
    return out


def check_lerobot(ds: LeRobotData) -> None:
    """Verify a dataset read by :func:`read_lerobot`.

    Checks: episode indices 0..E-1 and ``total_episodes``; lengths contiguous
    (``dataset_from_index``/``dataset_to_index``, ``index`` = 0..N-1,
    ``frame_index`` = 0..len-1 per episode); data file pointers, file row
    counts and ``total_frames`` agree; ``timestamp`` = ``frame_index / fps``
    within 1e-4 s; task and subtask indices in range; every feature present
    with its shape; v3.0 file limits; video files present with one frame per
    data frame at the right times; statistics for every feature.

    Raises
    ------
    DataError
        Naming the first failed check.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    info = ds.info
    where = ds.root
    eps = ds.episodes
    n_ep = len(eps)
    idx = [int(r["episode_index"]) for r in eps]
    if idx != list(range(n_ep)):
        raise DataError(f"{where}: episode indices are not contiguous 0..{n_ep - 1} (found {idx[:8]}…)")
    if int(info["total_episodes"]) != n_ep:
        raise DataError(f"{where}: info total_episodes {info['total_episodes']} but {n_ep} episodes in meta")
    expect = 0
    for r in eps:
        a, b, n = int(r["dataset_from_index"]), int(r["dataset_to_index"]), int(r["length"])
        if n <= 0 or a != expect or b - a != n:
            raise DataError(f"{where}: episode {r['episode_index']}: dataset_from_index {a}, dataset_to_index {b}, "
                            f"length {n}; expected from {expect} to {expect + n}")
        expect = b
    total = ds.data.num_rows
    if expect != total or int(info["total_frames"]) != total:
        raise DataError(f"{where}: total_frames {info['total_frames']}, episode lengths sum to {expect}, "
                        f"data files hold {total} rows")
    fps = ds.fps
    if not fps > 0:
        raise DataError(f"{where}: fps {fps} is not positive")
    feats = info["features"]
    for k in STANDARD:
        if k not in feats or k not in ds.data.column_names:
            raise DataError(f"{where}: standard column {k!r} missing from features or data")
    for k, f in feats.items():
        if f.get("dtype") == "video":
            continue
        if k not in ds.data.column_names:
            raise DataError(f"{where}: feature {k!r} has no data column")
        col = ds.data.column(k)
        shape = list(f["shape"])
        if pa.types.is_fixed_size_list(col.type):
            if [col.type.list_size] != shape:
                raise DataError(f"{where}: feature {k!r}: shape {shape} in info.json, {col.type.list_size} in data")
        elif pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            import pyarrow.compute as pc

            lens = pc.list_value_length(col).to_numpy(zero_copy_only=False)
            if len(shape) != 1 or (len(lens) and (lens != shape[0]).any()):
                raise DataError(f"{where}: feature {k!r}: shape {shape} in info.json, rows of other lengths in data")
        elif shape != [1]:
            raise DataError(f"{where}: feature {k!r}: shape {shape} in info.json, scalar in data")
    index = ds.column("index")
    if not np.array_equal(index, np.arange(total)):
        raise DataError(f"{where}: column 'index' is not 0..{total - 1}")
    epi = ds.column("episode_index")
    fi = ds.column("frame_index")
    ts = ds.column("timestamp").astype(np.float64)
    lengths = np.array([int(r["length"]) for r in eps], dtype=np.int64)
    want_ep = np.repeat(np.arange(n_ep), lengths)
    if not np.array_equal(epi, want_ep):
        bad = int(np.flatnonzero(epi != want_ep)[0])
        raise DataError(f"{where}: row {bad}: episode_index {epi[bad]}, expected {want_ep[bad]} "
                        f"from the episode lengths")
    starts = np.repeat(np.cumsum(lengths) - lengths, lengths)
    want_fi = np.arange(total) - starts
    if not np.array_equal(fi, want_fi):
        bad = int(np.flatnonzero(fi != want_fi)[0])
        raise DataError(f"{where}: row {bad} (episode {epi[bad]}): frame_index {fi[bad]}, expected {want_fi[bad]}")
    dev = np.abs(ts - fi / fps)
    if total and dev.max() > TOLERANCE_S:
        bad = int(np.argmax(dev))
        raise DataError(f"{where}: row {bad} (episode {epi[bad]}): timestamp {ts[bad]:.6f} s is not frame_index/fps "
                        f"= {fi[bad] / fps:.6f} s within {TOLERANCE_S:g} s")
    ti = ds.column("task_index")
    if total and (ti.min() < 0 or ti.max() >= len(ds.tasks)):
        raise DataError(f"{where}: task_index outside 0..{len(ds.tasks) - 1}")
    if int(info["total_tasks"]) != len(ds.tasks):
        raise DataError(f"{where}: total_tasks {info['total_tasks']} but {len(ds.tasks)} tasks in meta")
    for r in eps:
        sl = slice(int(r["dataset_from_index"]), int(r["dataset_to_index"]))
        got = {ds.tasks[i] for i in np.unique(ti[sl])}
        if got != set(r["tasks"]):
            raise DataError(f"{where}: episode {r['episode_index']}: tasks {sorted(r['tasks'])} in meta, "
                            f"{sorted(got)} in its frames")
    if "subtask_index" in ds.data.column_names:
        if ds.subtasks is None:
            raise DataError(f"{where}: data has subtask_index but there is no subtasks table")
        si = ds.column("subtask_index")
        if total and (si.min() < 0 or si.max() >= len(ds.subtasks)):
            raise DataError(f"{where}: subtask_index outside 0..{len(ds.subtasks) - 1}")
    if ds.version == "v2.1":
        for r in eps:
            if r["_rows_in_file"] != r["length"]:
                raise DataError(f"{where}: episode {r['episode_index']}: file holds {r['_rows_in_file']} rows, "
                                f"length is {r['length']}")
    else:
        chunks = int(info["chunks_size"])
        by_file: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for r in eps:
            by_file.setdefault((int(r["data/chunk_index"]), int(r["data/file_index"])), []).append(r)
        for (c, f), rows in by_file.items():
            if f >= chunks:
                raise DataError(f"{where}: data file index {f} >= chunks_size {chunks}")
            p = ds.root / info["data_path"].format(chunk_index=c, file_index=f)
            n_rows = pq.read_metadata(p).num_rows
            if n_rows != sum(int(r["length"]) for r in rows):
                raise DataError(f"{p}: {n_rows} rows, but the episodes pointing at it have "
                                f"{sum(int(r['length']) for r in rows)}")
            first = pq.read_table(p, columns=["index"]).column("index").to_numpy()
            if len(first) and first[0] != int(rows[0]["dataset_from_index"]):
                raise DataError(f"{p}: first index {first[0]}, but episode {rows[0]['episode_index']} "
                                f"starts at {rows[0]['dataset_from_index']}")
    for k in feats:
        if k not in ds.stats:
            raise DataError(f"{where}: meta/stats.json has no statistics for {k!r}")
        cnt = int(np.asarray(ds.stats[k]["count"]).reshape(-1)[0])
        if feats[k].get("dtype") != "video" and cnt != total:
            raise DataError(f"{where}: statistics of {k!r} count {cnt} frames, the data has {total}")
    for e in range(n_ep):
        if e not in ds.episodes_stats:
            raise DataError(f"{where}: no statistics for episode {e}")
    for key in ds.video_keys:
        _check_video(ds, key)


def _check_video(ds: LeRobotData, key: str) -> None:
    period = 1.0 / ds.fps
    by_path: dict[Path, list[int]] = {}
    for e in range(len(ds.episodes)):
        by_path.setdefault(ds.video_path(e, key), []).append(e)
    for p, eps in by_path.items():
        if not p.is_file():
            raise DataError(f"{p}: missing (video {key!r} of episode {eps[0]})")
        times, width, height = video_packet_times(p)
        shape = list(ds.info["features"][key]["shape"])
        if shape[:2] != [height, width]:
            raise DataError(f"{p}: video is {width}x{height}, features[{key!r}] says shape {shape}")
        expect = 0.0
        for e in eps:
            a, b = ds.video_window(e, key)
            n = int(ds.episodes[e]["length"])
            if abs(a - expect) > TOLERANCE_S or abs((b - a) - n * period) > TOLERANCE_S:
                raise DataError(f"{p}: episode {e} window {a:.6f}-{b:.6f} s; expected {expect:.6f}-"
                                f"{expect + n * period:.6f} s")
            sel = times[(times >= a - TOLERANCE_S) & (times < b - TOLERANCE_S)]
            want = a + np.arange(n) * period
            if len(sel) != n or np.abs(sel - want).max() > TOLERANCE_S:
                raise DataError(f"{p}: episode {e}: {len(sel)} video frames in its window, {n} data frames "
                                f"(or their times are off k/fps by more than {TOLERANCE_S:g} s)")
            expect = b
        if len(times) != sum(int(ds.episodes[e]["length"]) for e in eps):
            raise DataError(f"{p}: {len(times)} video frames, the episodes in it have "
                            f"{sum(int(ds.episodes[e]['length']) for e in eps)}")
