"""Synthetic dVRK ROS bags and a tiny RLDS dataset (``sample_data/ros``, ``sample_data/rlds``).

``ros/``
    One two-arm recording (PSM1, PSM2), 2 s at 100 Hz, written twice by
    ``rosbags``: as a ROS 1 bag (``psm_pair.bag``) and as a rosbag2 MCAP folder
    (``psm_pair_mcap/``). Topics per arm: ``measured_cp`` (PoseStamped, frame
    ``ECM``), ``setpoint_cp``, ``measured_js`` (6 joints, stamped 40 µs after
    measured_cp), ``jaw/measured_js`` (50 Hz), ``measured_cv``. PSM1's tip
    moves on a 2 cm circle in x-y while turning about z; PSM2 mirrors it in y.
    Message 150 of PSM1/measured_cp repeats the stamp of message 149 (real
    recordings do this). ``GROUND_TRUTH.json`` gives the closed-form motion.
``rlds/suture_sim/1.0.0/``
    A TFDS-prepared RLDS dataset: split ``train`` (3 episodes of 1, 6 and 9
    steps, in 2 shards) and ``val`` (1 episode of 4 steps). 4-D state and
    action with ``s[t+1] = s[t] + a[t]``, one instruction per episode, a
    16×16 JPEG frame per step. ``GROUND_TRUTH.json`` lists every value.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

T0 = 1_700_000_000_000_000_000
R = 0.02
OMEGA = 2 * np.pi / 3.0
N = 200
ARMS = {"PSM1": 1.0, "PSM2": -1.0}


def motion(t: np.ndarray, sign: float) -> dict[str, np.ndarray]:
    """Closed-form pose (m, quaternion xyzw), joints (rad) and jaw (rad) at times t (s)."""
    half = 0.5 * OMEGA * t
    out = {"x": 0.1 + R * np.cos(OMEGA * t), "y": sign * R * np.sin(OMEGA * t), "z": np.full_like(t, -0.12),
           "qx": np.zeros_like(t), "qy": np.zeros_like(t), "qz": np.sin(half), "qw": np.cos(half),
           "jaw": 0.4 + 0.3 * np.sin(2 * np.pi * t / 1.5)}
    for j in range(6):
        out[f"j{j}"] = 0.1 * j + 0.05 * t
    return out


def _msgs(ts: Any, ros1: bool) -> list[tuple[int, str, str, Any]]:
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Point, Quat, Vec = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]

    def hdr(stamp: int, frame: str) -> Any:
        st = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
        return Header(seq=0, stamp=st, frame_id=frame) if ros1 else Header(stamp=st, frame_id=frame)

    rows: list[tuple[int, str, str, Any]] = []
    t = np.arange(N) * 0.01
    for arm, sign in ARMS.items():
        m = motion(t, sign)
        stamps = T0 + np.round(t * 1e9).astype(np.int64)
        cp_stamps = stamps.copy()
        if arm == "PSM1":
            cp_stamps[150] = cp_stamps[149]
        for i in range(N):
            s = int(stamps[i])
            recv = s + 300_000
            pose = T["geometry_msgs/msg/Pose"](position=Point(x=m["x"][i], y=m["y"][i], z=m["z"][i]),
                                               orientation=Quat(x=0.0, y=0.0, z=m["qz"][i], w=m["qw"][i]))
            rows.append((recv, f"/{arm}/measured_cp", "geometry_msgs/msg/PoseStamped",
                         T["geometry_msgs/msg/PoseStamped"](header=hdr(int(cp_stamps[i]), "ECM"), pose=pose)))
            sp = T["geometry_msgs/msg/Pose"](position=Point(x=m["x"][i] + 0.0005, y=m["y"][i], z=m["z"][i]),
                                             orientation=Quat(x=0.0, y=0.0, z=m["qz"][i], w=m["qw"][i]))
            rows.append((recv + 1, f"/{arm}/setpoint_cp", "geometry_msgs/msg/PoseStamped",
                         T["geometry_msgs/msg/PoseStamped"](header=hdr(s, "ECM"), pose=sp)))
            tj = t[i] + 40e-6
            joints = np.array([0.1 * j + 0.05 * tj for j in range(6)])
            rows.append((recv + 2, f"/{arm}/measured_js", "sensor_msgs/msg/JointState",
                         T["sensor_msgs/msg/JointState"](header=hdr(s + 40_000, ""),
                                                         name=[f"outer_{k}" for k in range(6)], position=joints,
                                                         velocity=np.full(6, 0.05), effort=np.zeros(6))))
            v = np.array([-R * OMEGA * np.sin(OMEGA * t[i]), sign * R * OMEGA * np.cos(OMEGA * t[i]), 0.0])
            tw = T["geometry_msgs/msg/Twist"](linear=Vec(x=v[0], y=v[1], z=v[2]), angular=Vec(x=0.0, y=0.0, z=OMEGA))
            rows.append((recv + 3, f"/{arm}/measured_cv", "geometry_msgs/msg/TwistStamped",
                         T["geometry_msgs/msg/TwistStamped"](header=hdr(s, arm), twist=tw)))
            if i % 2 == 0:
                rows.append((recv + 4, f"/{arm}/jaw/measured_js", "sensor_msgs/msg/JointState",
                             T["sensor_msgs/msg/JointState"](header=hdr(s, ""), name=["jaw"],
                                                             position=np.array([m["jaw"][i]]),
                                                             velocity=np.zeros(0), effort=np.zeros(0))))
    rows.sort(key=lambda r: r[0])
    return rows


def make_bags(d: Path) -> None:
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    d.mkdir(parents=True, exist_ok=True)
    bag = d / "psm_pair.bag"
    bag.unlink(missing_ok=True)
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(bag) as w:
        conns: dict[str, Any] = {}
        for recv, topic, mt, msg in _msgs(ts1, ros1=True):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, mt, typestore=ts1)
            w.write(conns[topic], recv, ts1.serialize_ros1(msg, mt))
    folder = d / "psm_pair_mcap"
    if folder.exists():
        shutil.rmtree(folder)
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    with Writer2(folder, version=8, storage_plugin=StoragePlugin.MCAP) as w2:
        conns = {}
        for recv, topic, mt, msg in _msgs(ts2, ros1=False):
            if topic not in conns:
                conns[topic] = w2.add_connection(topic, mt, typestore=ts2)
            w2.write(conns[topic], recv, ts2.serialize_cdr(msg, mt))
    truth = {
        "recording": "psm_pair.bag and psm_pair_mcap/ hold the same messages",
        "rows": N - 1, "rate_hz": 100.0, "t0_ns": T0, "clock": "/PSM1/measured_cp",
        "repeated_stamps": {"/PSM1/measured_cp": 1, "note": "message 150 repeats message 149's stamp; "
                            "the later message (x at t = 1.50 s) is kept, at t = 1.49 s"},
        "motion": "x = 0.1 + 0.02 cos(w t), y = s 0.02 sin(w t), z = -0.12, q = (0, 0, sin(w t/2), cos(w t/2)), "
                  "w = 2 pi / 3 rad/s, s = +1 (psm1) or -1 (psm2); jaw = 0.4 + 0.3 sin(2 pi t / 1.5) at 50 Hz; "
                  "j_k = 0.1 k + 0.05 t (stamped 40 us after measured_cp, so interpolated exactly, except row 0, "
                  "which precedes the first joint sample and takes it); "
                  "setpoint x = x + 0.0005; measured_cv = d/dt of the position, angular z = w",
        "frames": {"measured_cp": "ECM", "measured_cv": "PSM1 / PSM2"},
        "joint_names": [f"outer_{k}" for k in range(6)],
    }
    (d / "GROUND_TRUTH.json").write_text(json.dumps(truth, indent=2) + "\n")


def _jpeg(seed: int) -> bytes:
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((16, 16, 3), int(rng.integers(0, 255)), np.uint8)
    img[4:12, 4:12] = (rng.random(3) * 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    return buf.tobytes()


def make_rlds(d: Path) -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from surgcli.formats.rlds import write_dataset

    rng = np.random.default_rng(11)
    instr = ["pick up the needle", "hand the needle over", "pull the suture through", "drop the needle"]
    splits: dict[str, list[dict[str, Any]]] = {"train": [], "val": []}
    truth: dict[str, Any] = {}
    for e, (split, n) in enumerate((("train", 1), ("train", 6), ("train", 9), ("val", 4))):
        a = np.round(rng.normal(scale=0.1, size=(n, 4)), 3).astype(np.float32)
        s = np.zeros((n, 4), np.float32)
        s[0] = np.round(rng.normal(size=4), 3)
        for k in range(n - 1):
            s[k + 1] = s[k] + a[k]
        last = np.arange(n) == n - 1
        splits[split].append({
            "steps": {"observation": {"state": s, "image": [_jpeg(100 * e + k) for k in range(n)]},
                      "action": a, "language_instruction": [instr[e]] * n,
                      "reward": last.astype(np.float32), "discount": np.ones(n, np.float32),
                      "is_first": np.arange(n) == 0, "is_last": last, "is_terminal": last},
            "episode_metadata": {"episode_id": e, "file_path": f"sim/episode_{e}.npz"}})
        idx = len(splits[split]) - 1
        truth[f"{split}/{idx}"] = {"steps": n, "instruction": instr[e], "state": s.tolist(), "action": a.tolist(),
                                   "episode_id": e}
    root = d / "suture_sim" / "1.0.0"
    if root.exists():
        shutil.rmtree(root)
    write_dataset(root, "suture_sim", splits, shards=2, image_shape=(16, 16, 3))
    doc = {"dataset": "suture_sim/1.0.0", "demo ids": "<split>/<episode index in split>",
           "rule": "state[t+1] = state[t] + action[t] (float32)", "images": "16x16 JPEG, steps/observation/image",
           "episodes": truth}
    (d / "GROUND_TRUTH.json").write_text(json.dumps(doc, indent=1) + "\n")


def make(out: Path) -> None:
    make_bags(out / "ros")
    make_rlds(out / "rlds")


if __name__ == "__main__":
    import sys

    make(Path(sys.argv[1] if len(sys.argv) > 1 else "sample_data"))
