"""JIGSAWS: kinematics text, transcriptions and meta files (Gao et al., 2014).

Layout of the release::

    <root>/<Task>/kinematics/AllGestures/<Task>_<S><NNN>.txt   76 columns, 30 Hz
    <root>/<Task>/transcriptions/<Task>_<S><NNN>.txt          "start end Gk" (1-based, inclusive)
    <root>/<Task>/meta_file_<Task>.txt                        trial, skill, GRS, 6 GRS items

Kinematics columns (1-based): MTML 1–19, MTMR 20–38, PSM left 39–57, PSM right
58–76; each block is xyz (m), a row-major 3×3 rotation, linear velocity (m/s),
angular velocity (rad/s) and the gripper angle (rad). Arms become ``mtml``,
``mtmr``, ``psml``, ``psmr``.
"""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any

import numpy as np

from surgcli.errors import DataError
from surgcli.formats.base import Demo, Format, Item, ReadOptions

RATE_HZ = 30.0
N_COLUMNS = 76
ARMS = ("mtml", "mtmr", "psml", "psmr")
ARM_NAMES = {"mtml": "MTM left", "mtmr": "MTM right", "psml": "PSM left (slave left)",
             "psmr": "PSM right (slave right)"}
GRS_ITEMS = ("respect_for_tissue", "suture_needle_handling", "time_and_motion",
             "flow_of_operation", "overall_performance", "quality_of_final_product")
#: Gesture vocabulary of the JIGSAWS readme.
GESTURES = {
    "G1": "Reaching for needle with right hand",
    "G2": "Positioning needle",
    "G3": "Pushing needle through tissue",
    "G4": "Transferring needle from left to right",
    "G5": "Moving to center with needle in grip",
    "G6": "Pulling suture with left hand",
    "G7": "Pulling suture with right hand",
    "G8": "Orienting needle",
    "G9": "Using right hand to help tighten suture",
    "G10": "Loosening more suture",
    "G11": "Dropping suture at end and moving to end points",
    "G12": "Reaching for needle with left hand",
    "G13": "Making C loop around right hand",
    "G14": "Reaching for suture with right hand",
    "G15": "Pulling suture with both hands",
}
_TRIAL = re.compile(r"^(?P<task>.+)_(?P<surgeon>[A-Z])(?P<trial>[0-9]{3})$")
_GESTURE = re.compile(r"^G[0-9]+$")


# --- parsing ------------------------------------------------------------------

def parse_kinematics(raw: bytes, path: object, lenient: bool = False) -> tuple[np.ndarray, int]:
    """Parse a JIGSAWS kinematics file.

    Parameters
    ----------
    raw : bytes
        File content: whitespace-separated numbers, 76 per line.
    path : object
        Name used in error messages.
    lenient : bool
        Skip malformed lines instead of failing.

    Returns
    -------
    data : ndarray, shape (n, 76)
    skipped : int
        Number of lines skipped (lenient only).

    Raises
    ------
    DataError
        Empty file, a wrong column count, a non-number or a non-finite value,
        naming the line and column.
    """
    if not raw.strip():
        raise DataError(f"{path}: empty kinematics file (expected {N_COLUMNS} numbers per line)")
    try:  # fast path: numpy's C parser; any irregularity falls through to the diagnosis below
        data = np.loadtxt(io.BytesIO(raw), dtype=np.float64, ndmin=2)
        if data.shape[1] == N_COLUMNS and np.isfinite(data).all():
            return data, 0
    except ValueError:
        pass
    lines = raw.split(b"\n")
    if lines and not lines[-1].strip():
        lines = lines[:-1]
    # slow path: find and report (or skip) the bad lines
    rows: list[np.ndarray] = []
    skipped = 0
    for i, line in enumerate(lines, start=1):
        fields = line.split()
        problem = None
        if len(fields) != N_COLUMNS:
            problem = f"expected {N_COLUMNS} columns, found {len(fields)}"
        else:
            try:
                vals = np.array(fields, dtype=np.float64)
            except ValueError:
                for j, f in enumerate(fields, start=1):
                    try:
                        float(f)
                    except ValueError:
                        problem = f"column {j}: expected a number, found {f.decode(errors='replace')!r}"
                        break
            else:
                bad = np.flatnonzero(~np.isfinite(vals))
                if bad.size:
                    problem = f"column {bad[0] + 1}: expected a finite number, found {fields[bad[0]].decode()}"
        if problem is None:
            rows.append(vals)
        elif lenient:
            skipped += 1
        else:
            raise DataError(f"{path}:{i}: {problem}")
    if not rows:
        raise DataError(f"{path}: no valid kinematics lines (expected {N_COLUMNS} numbers per line)")
    return np.vstack(rows), skipped


def parse_transcription(text: str, n_frames: int, path: object,
                        lenient: bool = False) -> tuple[list[tuple[int, int, str]], int]:
    """Parse ``start end Gk`` lines into 0-based ``(start, stop, label)`` with exclusive stop.

    The file is 1-based and inclusive at both ends; CRLF and trailing spaces are
    tolerated.

    Returns
    -------
    segments : list of (int, int, str)
    fixed : int
        Lines clipped or skipped (lenient only).

    Raises
    ------
    DataError
        A line that does not parse, end before start, a range past the last
        frame, or overlapping ranges (strict mode).
    """
    segs: list[tuple[int, int, str]] = []
    fixed = 0
    for i, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue

        def bad(msg: str, line_no: int = i) -> None:
            raise DataError(f"{path}:{line_no}: {msg}")

        if len(fields) != 3 or not fields[0].isdigit() or not fields[1].isdigit() \
                or not _GESTURE.match(fields[2]):
            if lenient:
                fixed += 1
                continue
            bad(f"expected 'start end Gk' (1-based frames), found {line.strip()!r}")
        s, e, g = int(fields[0]), int(fields[1]), fields[2]
        if s < 1 or e < s:
            if lenient:
                fixed += 1
                continue
            bad(f"end {e} before start {s} (expected 1 <= start <= end)")
        if e > n_frames:
            if lenient:
                fixed += 1
                e = n_frames
                if e < s:
                    continue
            else:
                bad(f"range {s}-{e} goes past the last frame {n_frames} of the kinematics")
        if segs and s - 1 < segs[-1][1]:
            if lenient:
                fixed += 1
                continue
            bad(f"range {s}-{e} overlaps the previous range, which ends at {segs[-1][1]}")
        segs.append((s - 1, e, g))
    return segs, fixed


def parse_meta(text: str, path: object) -> dict[str, dict[str, Any]]:
    """Parse a ``meta_file_<Task>.txt``: trial, skill (N/I/E), GRS total, 6 GRS items.

    Fields are tab-separated, with empty fields (double tabs) ignored.
    """
    out: dict[str, dict[str, Any]] = {}
    for i, line in enumerate(text.splitlines(), start=1):
        fields = [f for f in re.split(r"\s+", line.strip()) if f]
        if not fields:
            continue
        if len(fields) != 9 or fields[1] not in ("N", "I", "E") or \
                not all(f.lstrip("-").isdigit() for f in fields[2:]):
            raise DataError(f"{path}:{i}: expected trial, skill (N/I/E), GRS and 6 GRS items, "
                            f"found {line.strip()!r}")
        out[fields[0]] = {
            "skill": fields[1],
            "grs": int(fields[2]),
            "grs_items": dict(zip(GRS_ITEMS, (int(v) for v in fields[3:]), strict=True)),
        }
    return out


def columns_from_kinematics(data: np.ndarray) -> dict[str, np.ndarray]:
    """Schema columns from the (n, 76) kinematics array (rotations → quaternions)."""
    from surgcli.kinematics import quat_from_matrix

    cols: dict[str, np.ndarray] = {}
    for b, arm in enumerate(ARMS):
        blk = data[:, 19 * b: 19 * (b + 1)]
        cols[f"{arm}_x"], cols[f"{arm}_y"], cols[f"{arm}_z"] = blk[:, 0], blk[:, 1], blk[:, 2]
        q = quat_from_matrix(blk[:, 3:12].reshape(-1, 3, 3))
        for k, f in enumerate(("qx", "qy", "qz", "qw")):
            cols[f"{arm}_{f}"] = q[:, k]
        for k, f in enumerate(("vx", "vy", "vz", "wx", "wy", "wz")):
            cols[f"{arm}_{f}"] = blk[:, 12 + k]
        cols[f"{arm}_jaw"] = blk[:, 18]
    return cols


# --- the format -----------------------------------------------------------------

def _kinematics_dir(task_dir: Path) -> Path:
    return task_dir / "kinematics" / "AllGestures"


def _is_task_dir(p: Path) -> bool:
    return _kinematics_dir(p).is_dir()


def _looks_like_kinematics(p: Path) -> bool:
    if p.suffix != ".txt" or not p.is_file():
        return False
    with open(p, "rb") as fh:
        first = fh.readline(20000)
    return len(first.split()) == N_COLUMNS


class JigsawsFormat(Format):
    """JIGSAWS kinematics, transcriptions and meta files."""

    name = "jigsaws"
    description = "JIGSAWS kinematics (76 columns, 30 Hz) with transcriptions and meta files"

    def detect(self, path: Path) -> bool:
        if path.is_dir():
            return _is_task_dir(path) or any(_is_task_dir(c) for c in sorted(path.iterdir()) if c.is_dir())
        return _looks_like_kinematics(path)

    def plan(self, sources: list[Path], options: ReadOptions) -> list[Item]:
        files: list[Path] = []
        for src in sources:
            if src.is_file():
                files.append(src)
            elif _is_task_dir(src):
                files.extend(sorted(_kinematics_dir(src).glob("*.txt")))
            elif src.is_dir():
                tasks = [c for c in sorted(src.iterdir()) if c.is_dir() and _is_task_dir(c)]
                if not tasks:
                    raise DataError(f"{src}: no JIGSAWS task folder (expected <Task>/kinematics/AllGestures/)")
                for t in tasks:
                    files.extend(sorted(_kinematics_dir(t).glob("*.txt")))
        return [Item(name=f.stem, paths=(f,)) for f in files]

    def read(self, item: Item, options: ReadOptions) -> list[Demo]:
        import pandas as pd

        path = item.paths[0]
        data, skipped = parse_kinematics(path.read_bytes(), path, options.lenient)
        notes = []
        if skipped:
            notes.append(f"{path}: skipped {skipped} malformed kinematics lines (--lenient)")
        n = len(data)
        name = path.stem
        m = _TRIAL.match(name)
        task_dir = path.parent.parent.parent if path.parent.name == "AllGestures" else None
        task = m["task"] if m else (task_dir.name if task_dir else "")
        info: dict[str, Any] = {"task": task, "surgeon": m["surgeon"] if m else None,
                                "trial": int(m["trial"]) if m else None, "skill": None, "grs": None,
                                "grs_items": None, "kinematics": str(path)}
        gesture = np.full(n, None, dtype=object)
        gesture_index = np.full(n, -1, dtype=np.int64)  # transcription line of each frame; -1: none
        if task_dir is not None:
            tr = task_dir / "transcriptions" / f"{name}.txt"
            if tr.is_file():
                segs, fixed = parse_transcription(tr.read_text(errors="replace"), n, tr, options.lenient)
                if fixed:
                    notes.append(f"{tr}: clipped or skipped {fixed} transcription lines (--lenient)")
                for k, (s, e, g) in enumerate(segs):
                    gesture[s:e] = g
                    gesture_index[s:e] = k
                info["transcription"] = str(tr)
            else:
                notes.append(f"{name}: no transcription; gestures are null")
            metas = sorted(task_dir.glob("meta_file_*.txt"))
            row = None
            for mf in metas:
                row = parse_meta(mf.read_text(errors="replace"), mf).get(name)
                if row:
                    info.update(row)
                    break
            if row is None:
                notes.append(f"{name}: no meta-file row; skill and GRS are null")
        else:
            notes.append(f"{name}: not inside <Task>/kinematics/AllGestures/; no transcription or meta file looked up")
        cols: dict[str, Any] = {"frame": np.arange(n, dtype=np.int64),
                                "t": np.arange(n, dtype=np.float64) / RATE_HZ}
        cols.update(columns_from_kinematics(data))
        cols["gesture"] = gesture
        cols["gesture_index"] = gesture_index
        df = pd.DataFrame(cols)
        units = {"position": "m", "velocity": "m/s", "angular_velocity": "rad/s", "jaw": "rad"}
        arm_meta = {a: {"name": ARM_NAMES[a], "frame": "JIGSAWS " + ("MTM" if a.startswith("mtm") else "PSM")
                        + " base (not stated by the release)", "units": units} for a in ARMS}
        return [Demo(name=name, df=df, info=info, arms=arm_meta, rate_hz=RATE_HZ, notes=notes)]
