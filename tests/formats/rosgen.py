"""Test helper: synthetic dVRK-like ROS 1 bags and ROS 2 MCAP bags written with ``rosbags``.

Messages are described as plain tuples so the tests state their ground truth
directly; serialisation is rosbags' (independent of surgcli's decoder).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

DVRK_BAG = Path("dvrk-kincalib/data/dvrk_recorded_motions/pitch_exp_traj_01_test_cropped.bag")


def typestore(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def make_msg(ts: Any, msgtype: str, stamp_ns: int, frame: str = "ECM", ros1: bool = False, **v: Any) -> Any:
    """A rosbags message object of ``msgtype`` with header stamp ``stamp_ns``.

    Keyword values: ``p`` (3,), ``q`` (4,) for poses/transforms; ``lin``, ``ang``
    (3,) for twists; ``names``, ``pos``, ``vel``, ``eff`` for joint states.
    """
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    hdr = Header(seq=0, stamp=stamp, frame_id=frame) if ros1 else Header(stamp=stamp, frame_id=frame)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p, q = v["p"], v["q"]
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                                           orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2],
                                                                                          w=q[3]))
        return T[msgtype](header=hdr, pose=pose)
    if msgtype == "geometry_msgs/msg/TransformStamped":
        p, q = v["p"], v["q"]
        tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
                                              rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2],
                                                                                         w=q[3]))
        return T[msgtype](header=hdr, child_frame_id=v.get("child", "tool"), transform=tr)
    if msgtype == "geometry_msgs/msg/TwistStamped":
        Vec = T["geometry_msgs/msg/Vector3"]
        lin, ang = v["lin"], v["ang"]
        tw = T["geometry_msgs/msg/Twist"](linear=Vec(x=lin[0], y=lin[1], z=lin[2]),
                                          angular=Vec(x=ang[0], y=ang[1], z=ang[2]))
        return T[msgtype](header=hdr, twist=tw)
    if msgtype == "sensor_msgs/msg/JointState":
        f64 = np.float64
        return T[msgtype](header=hdr, name=list(v.get("names", [])), position=np.asarray(v.get("pos", []), f64),
                          velocity=np.asarray(v.get("vel", []), f64), effort=np.asarray(v.get("eff", []), f64))
    raise ValueError(msgtype)


def write_bag(path: Path, topics: dict[str, tuple[str, list[tuple[int, int, dict[str, Any]]]]],
              ros1: bool) -> Path:
    """Write ``{topic: (msgtype, [(receive_ns, stamp_ns, values), ...])}``.

    ROS 1: a ``.bag`` file at ``path``. ROS 2: a rosbag2 MCAP folder at ``path``.
    Messages are written in receive-time order.
    """
    ts = typestore(ros1)
    rows = []
    for topic, (mt, msgs) in topics.items():
        for recv, stamp, vals in msgs:
            rows.append((recv, topic, mt, stamp, vals))
    rows.sort(key=lambda r: r[0])
    if ros1:
        from rosbags.rosbag1 import Writer

        w1 = Writer(path)
        with w1:
            conns = {t: w1.add_connection(t, mt, typestore=ts) for t, (mt, _) in topics.items()}
            for recv, topic, mt, stamp, vals in rows:
                msg = make_msg(ts, mt, stamp, ros1=True, **vals)
                w1.write(conns[topic], recv, ts.serialize_ros1(msg, mt))
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        w2 = Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP)
        with w2:
            conns = {t: w2.add_connection(t, mt, typestore=ts) for t, (mt, _) in topics.items()}
            for recv, topic, mt, stamp, vals in rows:
                msg = make_msg(ts, mt, stamp, ros1=False, **vals)
                w2.write(conns[topic], recv, ts.serialize_cdr(msg, mt))
    return path


def psm_recording(n: int = 50, t0: int = 1_700_000_000_000_000_000, dt: int = 10_000_000,
                  arm: str = "PSM1", jaw: bool = True, seed: int = 0) -> dict[str, Any]:
    """A smooth PSM recording: poses rotating about z, joints linear in time, a jaw, a twist.

    Returns the topic dict for :func:`write_bag` plus ground truth under ``"truth"``.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    stamps = t0 + k * dt
    ang = 0.01 * k
    pos = np.column_stack([0.1 + 0.001 * k, -0.05 + 0.0005 * k, 0.12 + 0.0 * k])
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(ang / 2), np.cos(ang / 2)])
    joints = np.column_stack([0.01 * k + i for i in range(6)])
    names = [f"outer_{i}" for i in range(6)]
    recv = stamps + 200_000 + rng.integers(0, 50_000, n)
    cp = [(int(recv[i]), int(stamps[i]), {"p": pos[i], "q": quat[i]}) for i in range(n)]
    sp = [(int(recv[i]) + 1, int(stamps[i]), {"p": pos[i] + 0.001, "q": quat[i]}) for i in range(n)]
    js = [(int(recv[i]) + 2, int(stamps[i]) + 20_000, {"names": names, "pos": joints[i], "vel": np.full(6, 0.01) / 0.01,
                                                      "eff": joints[i] * 2}) for i in range(n)]
    cv = [(int(recv[i]) + 3, int(stamps[i]), {"lin": pos[i], "ang": [0.0, 0.0, 1.0]}) for i in range(n)]
    topics: dict[str, Any] = {
        f"/{arm}/measured_cp": ("geometry_msgs/msg/PoseStamped", cp),
        f"/{arm}/setpoint_cp": ("geometry_msgs/msg/PoseStamped", sp),
        f"/{arm}/measured_js": ("sensor_msgs/msg/JointState", js),
        f"/{arm}/measured_cv": ("geometry_msgs/msg/TwistStamped", cv),
    }
    if jaw:
        topics[f"/{arm}/jaw/measured_js"] = ("sensor_msgs/msg/JointState",
                                             [(int(recv[i]) + 4, int(stamps[i]), {"names": ["jaw"],
                                                                                 "pos": [0.5 + 0.001 * i]})
                                              for i in range(n)])
    truth = {"stamps": stamps, "pos": pos, "quat": quat, "joints": joints, "names": names}
    return {"topics": topics, "truth": truth}
