"""`surg ingest` of ROS bags and MCAP as a user runs it, against rosbags; decoding and RLDS reading.

Whole-command rows (``benchmarks/_table.py``): ``surg ingest SRC -o demos.parquet`` as one
process, next to rosbags (``AnyReader`` + ``deserialize`` of every message, in-process: the
peer of issue 15, target ÷ peer ≤ 0.1) and surgcli's in-process read (the kernel), for

* the CRTK MCAP below (two arms, six topics, 120 000 messages);
* a synthetic dVRK ROS 1 bag: 60 000 ``PoseStamped`` on ``/PSM1/measured_cp`` and 60 000
  ``JointState`` on ``/PSM1/jaw/measured_js`` at 1 kHz (one minute), and the same as MCAP;
* the start-up floor (``FLOOR``: Python, NumPy, pyarrow with pandas, Typer) next to rosbags on
  the one-minute bag: no command can beat that ratio;
* the same dVRK bag ten minutes long (1 200 000 messages) and thirty minutes long (3 600 000
  messages; rosbags one run, no kernel row: each rosbags run takes minutes).

Then, as before, makes in a temporary folder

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

import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks._table import best, last_cpu, record, surg, time_command  # noqa: E402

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
    from surgcli.formats.mcap import McapFormat

    fmt = McapFormat()
    opts = fmt.options()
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
    opts = fmt.options(images="embed")
    t = time.perf_counter()
    steps = sum(len(d.df) for it in fmt.plan([root], opts) for d in fmt.read(it, opts))
    return nbytes / 1e6, time.perf_counter() - t, steps


def _jpeg(rng: np.random.Generator) -> bytes:
    import cv2

    img = (rng.random((48, 64, 3)) * 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def make_dvrk(path: Path, n: int, ros1: bool) -> int:
    """The synthetic dVRK recording: ``n`` PoseStamped + ``n`` JointState (jaw) at 1 kHz; returns messages."""
    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(0)
    t0 = 1_700_000_000_000_000_000
    pos, jaw = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        writer: object = W1(path)
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as W2

        writer = W2(path, version=8, storage_plugin=StoragePlugin.MCAP)
    with writer as w:  # type: ignore[attr-defined]
        c1 = w.add_connection("/PSM1/measured_cp", "geometry_msgs/msg/PoseStamped", typestore=ts)
        c2 = w.add_connection("/PSM1/jaw/measured_js", "sensor_msgs/msg/JointState", typestore=ts)
        m1: bytes | memoryview
        m2: bytes | memoryview
        for k in range(n):
            st = t0 + k * 1_000_000
            sec, nsec = divmod(st, 1_000_000_000)
            if ros1:  # ROS 1 serialisation written out (rosbags' serializer would dominate the set-up time)
                hdr = struct.pack("<III", k, sec, nsec) + struct.pack("<I", 9) + b"PSM1_base"
                m1 = hdr + struct.pack("<7d", *pos[k], *q[k])
                m2 = hdr + struct.pack("<II3s", 1, 3, b"jaw") + struct.pack("<IdIdId", 1, jaw[k, 0], 1, jaw[k, 1],
                                                                              1, jaw[k, 2])
            else:
                h = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                             frame_id="PSM1_base")
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=pos[k, 0], y=pos[k, 1], z=pos[k, 2]),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=q[k, 0], y=q[k, 1], z=q[k, 2], w=q[k, 3]))
                m1 = ts.serialize_cdr(T["geometry_msgs/msg/PoseStamped"](header=h, pose=pose),
                                      "geometry_msgs/msg/PoseStamped")
                js = T["sensor_msgs/msg/JointState"](header=h, name=["jaw"], position=jaw[k, :1].copy(),
                                                     velocity=jaw[k, 1:2].copy(), effort=jaw[k, 2:3].copy())
                m2 = ts.serialize_cdr(js, "sensor_msgs/msg/JointState")
            w.write(c1, st + 1000, m1)
            w.write(c2, st + 2000, m2)
    return 2 * n


def kernel_read(src: Path) -> float:
    """surgcli's in-process read of ``src`` (container, decoding, the table on one clock), best of 3, s."""
    from surgcli.formats.mcap import McapFormat
    from surgcli.formats.rosbag import RosbagFormat

    fmt = RosbagFormat() if src.suffix == ".bag" else McapFormat()
    opts = fmt.options()
    return best(lambda: fmt.read(fmt.plan([src], opts)[0], opts), 3)


def whole_command(label: str, src: Path, n_msgs: int, tmp: Path, long: bool = False) -> tuple[float, float]:
    """Record the ``surg ingest`` row of ``src``; return the peer's wall-clock and CPU time, s.

    ``long``: a recording of minutes (the 30-minute row): the command best of 2, rosbags one run, no
    kernel (each rosbags run takes minutes).
    """
    t_cmd = time_command(surg("ingest", str(src), "-o", str(tmp / "demos.parquet")), repeat=2 if long else 3)
    c_cmd = last_cpu()
    t_peer = best(lambda: bench_rosbags(src), 1 if long else 2)
    c_peer = last_cpu()
    t_kernel = None if long else kernel_read(src)
    record(f"`surg ingest` {label} ({n_msgs // 1000}k messages) -o demos.parquet", t_cmd,
           "rosbags AnyReader + deserialize" + (", one run" if long else ""), t_peer,
           "" if long else "read (decode + table)", t_kernel, target="÷ peer ≤ 0.1",
           cpu_s=c_cmd, peer_cpu_s=c_peer)
    return t_peer, c_peer


#: What any command building a table pays before reading a byte: the interpreter, NumPy, pyarrow and
#: its Parquet module (whose first array imports pandas, pyarrow's own pandas shim) and Typer.
FLOOR = "import numpy, pyarrow, pyarrow.parquet, typer; pyarrow.array([0.0])"


def start_up_floor(label: str, peer_s: float, peer_cpu_s: float) -> None:
    """Record the start-up floor of ``surg ingest`` next to rosbags' time on the same recording."""
    t = time_command([sys.executable, "-c", FLOOR], repeat=5)
    record(f"start-up floor: `python -c \"{FLOOR}\"` (vs rosbags on the {label})", t,
           "rosbags AnyReader + deserialize", peer_s, "", None, target="÷ peer is the least ÷ peer of a command",
           cpu_s=last_cpu(), peer_cpu_s=peer_cpu_s)


def main(n_steps: int = 10_000) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "bag"
        t = time.perf_counter()
        n_msgs = make_mcap(folder, n_steps)
        size = sum(p.stat().st_size for p in folder.glob("*.mcap")) / 1e6
        print(f"synthetic CRTK MCAP: {n_msgs} messages, {size:.1f} MB, written in {time.perf_counter() - t:.1f} s")
        whole_command("CRTK MCAP, 2 arms x 6 topics", folder, n_msgs, Path(tmp))
        bag1 = Path(tmp) / "dvrk.bag"
        n1 = make_dvrk(bag1, 60_000, ros1=True)
        peer1 = whole_command("dVRK ROS 1 bag, 1 kHz PoseStamped + JointState", bag1, n1, Path(tmp))
        start_up_floor("1-minute dVRK ROS 1 bag", *peer1)
        bag2 = Path(tmp) / "dvrk_mcap"
        n2 = make_dvrk(bag2, 60_000, ros1=False)
        whole_command("the same dVRK recording as MCAP", bag2, n2, Path(tmp))
        bag3 = Path(tmp) / "dvrk_10min.bag"  # a realistic recording: 10 minutes at 1 kHz
        n3 = make_dvrk(bag3, 600_000, ros1=True)
        whole_command("dVRK ROS 1 bag, 10 minutes at 1 kHz", bag3, n3, Path(tmp))
        bag3.unlink()
        bag4 = Path(tmp) / "dvrk_30min.bag"  # where the start-up is a tenth of the work: 30 minutes at 1 kHz
        n4 = make_dvrk(bag4, 1_800_000, ros1=True)
        whole_command("dVRK ROS 1 bag, 30 minutes at 1 kHz", bag4, n4, Path(tmp), long=True)
        bag4.unlink()
        runs = {
            "surgcli decode only": bench_surgcli_decode,
            "rosbags AnyReader + deserialize": bench_rosbags,
            "mcap-ros2-support decode": bench_mcap_ros2,
        }
        times = {label: min(fn(folder)[0] for _ in range(2)) for label, fn in runs.items()}
        ref = times["rosbags AnyReader + deserialize"]
        print(f"CRTK MCAP decoding alone:\n{'reader':36s} {'time s':>8s} {'msgs/s':>10s} {'÷ rosbags':>10s}")
        for label, s in times.items():
            print(f"{label:36s} {s:8.3f} {n_msgs / s:10.0f} {s / ref:10.2f}")
        mb, s, steps = bench_rlds(Path(tmp))
        print(f"RLDS read (CRC-32C checked, Example parse, JPEG embedded): {mb:.1f} MB, {steps} steps in "
              f"{s:.2f} s = {mb / s:.0f} MB/s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)
