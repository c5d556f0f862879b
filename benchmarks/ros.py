"""ROS 2 MCAP decoding and RLDS reading: surgcli against rosbags and mcap-ros2-support.

Makes, in a temporary folder,

* a synthetic dVRK-like MCAP bag (rosbag2 layout, written by ``rosbags``): two
  arms, six CRTK topics each, ``N_STEPS`` cycles (≥ 100 000 messages);
* a synthetic RLDS dataset (TFDS layout, JPEG frames), written by
  :mod:`surgcli.formats.rlds`;

then times, in one run,

1. ``surgcli``: ``McapFormat().read`` (container, batched CDR decoding, the
   table on one clock);
2. ``rosbags``: ``AnyReader`` plus ``deserialize`` of every CRTK message
   (decoding only, no table);
3. ``mcap-ros2-support``: ``iter_decoded_messages`` of every CRTK message
   (decoding only, no table);
4. ``surgcli`` decoding only (container plus ``crtk.decode_messages``), the
   like-for-like comparison with 2 and 3;

and prints times and ratios; the target is surgcli ≤ 0.5 × rosbags. Last, the
RLDS read throughput in MB/s of shard bytes.

Usage: ``python benchmarks/ros.py [N_STEPS]`` (default 10 000 cycles = 120 000 messages).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ARMS = ("PSM1", "PSM2")
N_JOINTS = 6


def make_mcap(folder: Path, n_steps: int) -> int:
    """Write the synthetic bag into ``folder`` (created); return its message count."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    PoseStamped, JointState = T["geometry_msgs/msg/PoseStamped"], T["sensor_msgs/msg/JointState"]
    Twist, Vec, TwistStamped = (T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Vector3"],
                                T["geometry_msgs/msg/TwistStamped"])
    rng = np.random.default_rng(0)
    t0 = 1_700_000_000_000_000_000
    n = 0
    with Writer(folder, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for arm in ARMS:
            for topic, mt in (("measured_cp", PoseStamped), ("setpoint_cp", PoseStamped),
                              ("measured_js", JointState), ("setpoint_js", JointState),
                              ("jaw/measured_js", JointState), ("measured_cv", TwistStamped)):
                conns[(arm, topic)] = w.add_connection(f"/{arm}/{topic}", mt.__msgtype__, typestore=ts)
        names = [f"joint_{i}" for i in range(N_JOINTS)]
        for k in range(n_steps):
            stamp = t0 + k * 5_000_000
            hdr = Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id="ECM")
            for arm in ARMS:
                p = rng.normal(size=3)
                q = rng.normal(size=4)
                q /= np.linalg.norm(q)
                pose = Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quat(x=q[0], y=q[1], z=q[2], w=q[3]))
                js = rng.normal(size=(3, N_JOINTS))
                msgs = {
                    "measured_cp": PoseStamped(header=hdr, pose=pose),
                    "setpoint_cp": PoseStamped(header=hdr, pose=pose),
                    "measured_js": JointState(header=hdr, name=names, position=js[0], velocity=js[1], effort=js[2]),
                    "setpoint_js": JointState(header=hdr, name=names, position=js[0],
                                              velocity=np.zeros(0), effort=js[2]),
                    "jaw/measured_js": JointState(header=hdr, name=["jaw"], position=js[0, :1],
                                                  velocity=js[1, :1], effort=js[2, :1]),
                    "measured_cv": TwistStamped(header=hdr, twist=Twist(linear=Vec(x=p[0], y=p[1], z=p[2]),
                                                                        angular=Vec(x=q[0], y=q[1], z=q[2]))),
                }
                for topic, m in msgs.items():
                    w.write(conns[(arm, topic)], stamp + 1000, ts.serialize_cdr(m, m.__msgtype__))
                    n += 1
    return n


def bench_surgcli(folder: Path) -> tuple[float, int]:
    from surgcli.formats.base import ReadOptions
    from surgcli.formats.mcap import McapFormat

    fmt = McapFormat()
    opts = ReadOptions()
    t = time.perf_counter()
    demo = fmt.read(fmt.plan([folder], opts)[0], opts)[0]
    return time.perf_counter() - t, len(demo.df)


def bench_surgcli_decode(folder: Path) -> tuple[float, int]:
    from surgcli.formats import crtk
    from surgcli.formats.mcap import bag_files, iter_raw

    t = time.perf_counter()
    msgs: dict[str, list[bytes]] = {}
    types: dict[str, str] = {}
    for topic, mt, _log, data in iter_raw(bag_files(folder), None):
        msgs.setdefault(topic, []).append(data)
        types[topic] = mt
    n = 0
    for topic, lst in msgs.items():
        crtk.decode_messages(types[topic], lst, ros1=False)
        n += len(lst)
    return time.perf_counter() - t, n


def bench_rosbags(folder: Path) -> tuple[float, int]:
    from rosbags.highlevel import AnyReader

    t = time.perf_counter()
    n = 0
    with AnyReader([folder]) as reader:
        for conn, _ts, raw in reader.messages(connections=reader.connections):
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return time.perf_counter() - t, n


def bench_mcap_ros2(folder: Path) -> tuple[float, int]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    t = time.perf_counter()
    n = 0
    for p in sorted(folder.glob("*.mcap")):
        with open(p, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _ in reader.iter_decoded_messages(log_time_order=False):
                n += 1
    return time.perf_counter() - t, n


def bench_rlds(folder: Path) -> tuple[float, float, int]:
    """Write a synthetic RLDS dataset and time reading it back; return (MB, s, steps)."""
    from surgcli.formats import rlds
    from surgcli.formats.base import ReadOptions

    rng = np.random.default_rng(1)
    episodes = []
    jpeg = _jpeg(rng)
    for e in range(60):
        n = 100
        a = rng.normal(size=(n, 7)).astype(np.float32)
        s = np.cumsum(a, axis=0).astype(np.float32)
        episodes.append({"steps": {"observation": {"state": s, "image": [jpeg] * n}, "action": a,
                                   "language_instruction": ["pick the needle"] * n,
                                   "reward": np.zeros(n, np.float32), "discount": np.ones(n, np.float32),
                                   "is_first": np.arange(n) == 0, "is_last": np.arange(n) == n - 1,
                                   "is_terminal": np.arange(n) == n - 1},
                         "episode_metadata": {"episode_id": e}})
    root = folder / "synthetic" / "1.0.0"
    rlds.write_dataset(root, "synthetic", {"train": episodes}, shards=2, image_shape=(48, 64, 3))
    nbytes = sum(p.stat().st_size for p in root.glob("*.tfrecord-*"))
    fmt = rlds.RldsFormat()
    opts = ReadOptions(extra={"images": "embed"})
    t = time.perf_counter()
    steps = sum(len(d.df) for it in fmt.plan([root], opts) for d in fmt.read(it, opts))
    return nbytes / 1e6, time.perf_counter() - t, steps


def _jpeg(rng: np.random.Generator) -> bytes:
    import cv2

    img = (rng.random((48, 64, 3)) * 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def main(n_steps: int = 10_000) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "bag"
        t = time.perf_counter()
        n_msgs = make_mcap(folder, n_steps)
        size = sum(p.stat().st_size for p in folder.glob("*.mcap")) / 1e6
        print(f"synthetic CRTK MCAP: {n_msgs} messages, {size:.1f} MB, written in {time.perf_counter() - t:.1f} s")
        runs = {
            "surgcli ingest (decode + table)": bench_surgcli,
            "surgcli decode only": bench_surgcli_decode,
            "rosbags AnyReader + deserialize": bench_rosbags,
            "mcap-ros2-support decode": bench_mcap_ros2,
        }
        times = {}
        for label, fn in runs.items():
            best = min(fn(folder)[0] for _ in range(2))
            times[label] = best
        ref = times["rosbags AnyReader + deserialize"]
        print(f"{'reader':36s} {'time s':>8s} {'msgs/s':>10s} {'÷ rosbags':>10s}")
        for label, s in times.items():
            print(f"{label:36s} {s:8.3f} {n_msgs / s:10.0f} {s / ref:10.2f}")
        ratio = times["surgcli ingest (decode + table)"] / ref
        print(f"surgcli ingest / rosbags = {ratio:.2f} (target ≤ 0.5: {'met' if ratio <= 0.5 else 'NOT met'}); "
              f"surgcli decode / mcap-ros2-support = "
              f"{times['surgcli decode only'] / times['mcap-ros2-support decode']:.2f}")
        mb, s, steps = bench_rlds(Path(tmp))
        print(f"RLDS read (CRC-32C checked, Example parse, JPEG embedded): {mb:.1f} MB, {steps} steps in "
              f"{s:.2f} s = {mb / s:.0f} MB/s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)
