"""Synthetic JIGSAWS-layout trials with known ground truth (``sample_data/jigsaws``).

Three Suturing trials of 300 frames (10 s at 30 Hz). Each PSM/MTM tool tip moves
through waypoints with minimum-jerk segments, one segment per gesture; the
gripper closes during "grasp" gestures. Velocities are the analytic
derivatives, rotations turn smoothly about a fixed axis. ``GROUND_TRUTH.json``
lists each trial's gesture segments (0-based, stop exclusive), waypoints and
meta values, so every reader and segmenter can be checked against it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RATE = 30.0
N = 300
TRIALS = {
    # name: (skill, grs, grs items, labelled)
    "Suturing_B001": ("N", 13, [3, 2, 1, 2, 2, 3], True),
    "Suturing_C001": ("I", 18, [3, 3, 3, 3, 3, 3], True),
    "Suturing_E001": ("E", 24, [4, 4, 4, 4, 4, 4], True),
    "Suturing_H001": (None, None, None, False),  # unlabelled, no meta row: like Suturing_H002
}
GESTURES = ["G1", "G5", "G8", "G2", "G3", "G6", "G4", "G11"]
GRASPING = {"G3", "G6", "G4"}


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk profile and its derivative wrt s, s in [0, 1]."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def _trial(rng: np.random.Generator, labelled: bool) -> tuple[np.ndarray, list[tuple[int, int, str]]]:
    t = np.arange(N) / RATE
    # gesture boundaries: 8 gestures starting at frame 6, irregular lengths
    lengths = rng.integers(25, 45, size=len(GESTURES)).astype(float)
    lengths = np.floor(lengths / lengths.sum() * (N - 10)).astype(int)
    bounds = np.concatenate([[6], 6 + np.cumsum(lengths)])
    bounds[-1] = N - 2
    segs = [(int(bounds[i]), int(bounds[i + 1]), GESTURES[i]) for i in range(len(GESTURES))]
    cols = []
    for arm in range(4):
        base = np.array([0.05 * (arm - 1.5), 0.02 * arm, 0.10 + 0.01 * arm])
        way = base + np.cumsum(rng.normal(0, 0.012, size=(len(GESTURES) + 1, 3)), axis=0)
        pos = np.repeat(way[:1], N, axis=0)
        vel = np.zeros((N, 3))
        for i, (s0, s1, _) in enumerate(segs):
            idx = np.arange(s0, s1)
            s = (idx - s0) / (s1 - s0)
            p, dp = _min_jerk(s)
            pos[idx] = way[i] + (way[i + 1] - way[i]) * p[:, None]
            vel[idx] = (way[i + 1] - way[i]) * dp[:, None] * RATE / (s1 - s0)
        pos[segs[-1][1]:] = way[-1]
        # orientation: rotation about a fixed axis, angle = smooth function of time
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = 0.3 * np.sin(2 * np.pi * t / 10.0 + arm)
        dang = 0.3 * 2 * np.pi / 10.0 * np.cos(2 * np.pi * t / 10.0 + arm)
        kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(ang)[:, None, None] * kx + (1 - np.cos(ang))[:, None, None] * (kx @ kx)
        w = axis * dang[:, None]
        grip = np.full(N, 0.5)
        for s0, s1, g in segs:
            if g in GRASPING:
                grip[s0:s1] = -0.2
        cols.append(np.column_stack([pos, rot.reshape(N, 9), vel, w, grip]))
    return np.hstack(cols), segs if labelled else []


def make(out: Path) -> None:
    rng = np.random.default_rng(20261214)
    task = out / "jigsaws" / "Suturing"
    kin = task / "kinematics" / "AllGestures"
    trans = task / "transcriptions"
    kin.mkdir(parents=True, exist_ok=True)
    trans.mkdir(parents=True, exist_ok=True)
    truth: dict[str, dict[str, object]] = {}
    meta_lines = []
    for name, (skill, grs, items, labelled) in TRIALS.items():
        data, segs = _trial(rng, labelled)
        with open(kin / f"{name}.txt", "w", newline="\n") as fh:
            for row in data:
                fh.write("".join(f"{v:16.8f}" for v in row)[1:] + " \n")
        if labelled:
            with open(trans / f"{name}.txt", "w", newline="") as fh:
                for s0, s1, g in segs:
                    fh.write(f"{s0 + 1} {s1} {g} \r\n")  # 1-based, inclusive
            meta_lines.append("\t".join([name, "", skill, str(grs), "", *map(str, items)]) + "\r\n")
        truth[name] = {"frames": N, "segments": [list(s) for s in segs], "skill": skill, "grs": grs,
                       "grs_items": items}
    (task / "meta_file_Suturing.txt").write_text("".join(meta_lines), newline="")
    (out / "jigsaws" / "GROUND_TRUTH.json").write_text(json.dumps(
        {"about": "synthetic JIGSAWS-layout trials made by scripts/sample/jigsaws.py; segments are 0-based "
                  "[start, stop) frames; gripper closed (-0.2 rad) during G3, G6, G4, else open (0.5 rad)",
         "rate_hz": RATE, "trials": truth}, indent=1) + "\n")
