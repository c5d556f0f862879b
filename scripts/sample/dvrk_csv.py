"""Synthetic dVRK CSV exports in the three layouts (``sample_data/dvrk_csv``).

One PSM1 recording, 4 s at 100 Hz: the tool tip moves on a circle of radius
2 cm in the x-y plane while rotating about z, and the jaw opens and closes.
Layout (a): ``PSM1-measured_cp.csv``, ``PSM1-setpoint_cp.csv`` and
``PSM1_jaw_measured_js.csv`` as ``rostopic echo -p`` writes them (the jaw topic at
50 Hz, on its own clock, with two repeated stamps in measured_cp). Layout (b):
``wide.csv``. Layout (c): ``custom.csv`` with ``custom.map.json`` (axis-angle
rotations, time in ms). ``GROUND_TRUTH.json`` gives the closed-form motion.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

T0 = 1_700_000_000_000_000_000
R = 0.02
OMEGA = 2 * np.pi / 4.0


def motion(t: np.ndarray) -> dict[str, np.ndarray]:
    """Closed-form pose and jaw at times t (s)."""
    half = 0.5 * OMEGA * t
    return {"x": 0.1 + R * np.cos(OMEGA * t), "y": R * np.sin(OMEGA * t), "z": np.full_like(t, -0.12),
            "qx": np.zeros_like(t), "qy": np.zeros_like(t), "qz": np.sin(half), "qw": np.cos(half),
            "jaw": 0.4 + 0.3 * np.sin(2 * np.pi * t / 2.0)}


def make(out: Path) -> None:
    d = out / "dvrk_csv"
    d.mkdir(parents=True, exist_ok=True)
    head = "%time,field.header.seq,field.header.stamp,field.header.frame_id,"
    t = np.arange(400) * 0.01
    stamps = T0 + np.round(t * 1e9).astype(np.int64)
    stamps[[101, 202]] = stamps[[100, 201]]  # two repeated header stamps, as real recordings have
    m = motion(t)
    for topic, off in (("measured_cp", 0.0), ("setpoint_cp", 0.0005)):
        rows = [f"{s + 300_000},{i},{s},ECM," + ",".join(repr(float(m[k][i] + (off if k == 'x' else 0)))
                                                         for k in ("x", "y", "z", "qx", "qy", "qz", "qw"))
                for i, s in enumerate(stamps)]
        cols = ",".join([f"field.pose.position.{a}" for a in "xyz"] + [f"field.pose.orientation.{a}" for a in "xyzw"])
        (d / f"PSM1-{topic}.csv").write_text(head + cols + "\n" + "\n".join(rows) + "\n")
    tj = np.arange(200) * 0.02 + 0.005
    mj = motion(tj)
    sj = T0 + np.round(tj * 1e9).astype(np.int64)
    rows = [f"{s},{i},{s},,jaw,{float(mj['jaw'][i])!r},0.0,0.0" for i, s in enumerate(sj)]
    (d / "PSM1_jaw_measured_js.csv").write_text(head + "field.name0,field.position0,field.velocity0,field.effort0\n"
                                                + "\n".join(rows) + "\n")
    # (b) wide
    lines = ["timestamp,PSM1_position_x,PSM1_position_y,PSM1_position_z,PSM1_orientation_x,PSM1_orientation_y,"
             "PSM1_orientation_z,PSM1_orientation_w,PSM1_gripper_angle"]
    for i in range(len(t)):
        lines.append(",".join([repr(float(t[i]))] + [repr(float(m[k][i])) for k in
                                                    ("x", "y", "z", "qx", "qy", "qz", "qw", "jaw")]))
    (d / "wide.csv").write_text("\n".join(lines) + "\n")
    # (c) custom header + column map
    rv = 2 * np.arctan2(m["qz"], m["qw"])
    lines = ["time_ms,tip_x,tip_y,tip_z,rot_x,rot_y,rot_z,grip"]
    for i in range(len(t)):
        vals = (m["x"][i], m["y"][i], m["z"][i], 0.0, 0.0, rv[i], m["jaw"][i])
        lines.append(",".join([f"{t[i] * 1000:.1f}"] + [repr(float(v)) for v in vals]))
    (d / "custom.csv").write_text("\n".join(lines) + "\n")
    (d / "custom.map.json").write_text(json.dumps({
        "time": {"column": "time_ms", "unit": "ms"}, "arm": "psm1", "frame": "ECM",
        "columns": {"x": "tip_x", "y": "tip_y", "z": "tip_z", "jaw": "grip"},
        "rotation": {"type": "rotvec", "columns": ["rot_x", "rot_y", "rot_z"]}}, indent=1) + "\n")
    (d / "GROUND_TRUTH.json").write_text(json.dumps({
        "about": "made by scripts/sample/dvrk_csv.py",
        "motion": "x = 0.1 + 0.02 cos(w t), y = 0.02 sin(w t), z = -0.12 m, rotation w t about z, "
                  "jaw = 0.4 + 0.3 sin(pi t) rad, w = 2 pi / 4 rad/s; setpoint_cp = measured_cp + 0.5 mm in x",
        "rate_hz": 100, "samples": 400, "repeated_stamps_measured_cp": 2, "jaw_rate_hz": 50,
        "start_stamp_ns": T0}, indent=1) + "\n")
