"""Test helper: turn the real dVRK ROS 1 bag into ``rostopic echo -p`` CSVs, with rosbags."""

from __future__ import annotations

from pathlib import Path

import numpy as np

BAG = Path("dvrk-kincalib/data/dvrk_recorded_motions/pitch_exp_traj_01_test_cropped.bag")


def read_bag(bag: Path) -> dict[str, list[tuple[int, int, object]]]:
    """{topic: [(receive_ns, header_stamp_ns, msg), ...]} for every message in the bag."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, int, object]]] = {}
    with AnyReader([bag]) as reader:
        for conn, ts, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            st = msg.header.stamp
            out.setdefault(conn.topic, []).append((ts, st.sec * 1_000_000_000 + st.nanosec, msg))
    return out


def write_echo_csvs(bag: Path, out_dir: Path, transform: bool = False) -> dict[str, Path]:
    """Write one CSV per topic as ``rostopic echo -p`` does; file names ``PSM2-measured_cp.csv``."""
    msgs = read_bag(bag)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for topic, rows in msgs.items():
        arm, name = topic.strip("/").split("/", 1)
        head = ["%time", "field.header.seq", "field.header.stamp", "field.header.frame_id"]
        lines = []
        kind = type(rows[0][2]).__name__
        for recv, stamp, m in rows:
            base = [str(recv), str(m.header.seq if hasattr(m.header, "seq") else 0), str(stamp),
                    m.header.frame_id]
            if hasattr(m, "pose"):
                p, q = m.pose.position, m.pose.orientation
                vals = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
            elif hasattr(m, "twist"):
                a, b = m.twist.linear, m.twist.angular
                vals = [a.x, a.y, a.z, b.x, b.y, b.z]
            else:
                vals = [*m.name, *np.asarray(m.position), *np.asarray(m.velocity), *np.asarray(m.effort)]
            lines.append(",".join(base + [repr(float(v)) if not isinstance(v, str) else v for v in vals]))
        m0 = rows[0][2]
        if hasattr(m0, "pose"):
            if transform:
                cols = [f"field.transform.translation.{a}" for a in "xyz"] + \
                       [f"field.transform.rotation.{a}" for a in "xyzw"]
            else:
                cols = [f"field.pose.position.{a}" for a in "xyz"] + [f"field.pose.orientation.{a}" for a in "xyzw"]
        elif hasattr(m0, "twist"):
            cols = [f"field.twist.linear.{a}" for a in "xyz"] + [f"field.twist.angular.{a}" for a in "xyz"]
        else:
            n = len(m0.name)
            cols = [f"field.name{k}" for k in range(n)] + [f"field.position{k}" for k in range(len(m0.position))] + \
                   [f"field.velocity{k}" for k in range(len(m0.velocity))] + \
                   [f"field.effort{k}" for k in range(len(m0.effort))]
        p = out_dir / f"{arm}-{name.replace('/', '_')}.csv"
        p.write_text(",".join(head + cols) + "\n" + "\n".join(lines) + "\n")
        paths[topic] = p
        assert kind
    return paths
