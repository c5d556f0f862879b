"""Scale: ingest and learn-dmp at 1 and 2 jobs and on a 2-worker Dask cluster; peak memory of ingest.

Run: ``python benchmarks/scale.py [--demos 2000] [--rlds-gb 2.0] [--memory-copies 4] [--no-dask]
[--no-baseline] [--keep DIR]``.

1. Makes a synthetic JIGSAWS-layout dataset of ``--demos`` trials (kinematics
   with smooth tool-tip motion and rotations, transcriptions), then times
   ``ingest`` (streamed, to a Parquet file) and ``learn-dmp`` (one DMP action
   per gesture segment of the right PSM) in this process with ``jobs=1``, ``jobs=2``
   and on a ``dask.distributed.LocalCluster`` of 2 single-threaded worker
   processes on loopback, and checks that every output equals the ``jobs=1``
   one.
2. Makes a synthetic RLDS (TFDS) dataset of at least ``--rlds-gb`` GB (shards
   of episodes with JPEG frames) and measures the peak RSS of ``surg ingest``
   in a child process, with the frames skipped and with them embedded in the
   table (``--images embed``: the output is as large as the input), next to
   the in-memory path (``ingest()`` then ``write_table``) for the embedded case.

3. Peak RSS of ``segment`` (motion cues) and ``learn-dmp`` in a child process,
   streamed (what the commands do: a chunk of demos at a time) and with the
   whole table read first, over the ingested table and over one
   ``--memory-copies`` times longer (the same demos under new ids): streamed
   memory stays flat as the table grows; whole-table memory grows with it.

Prints wall times, speed-ups and peak RSS; asserts nothing but the equalities.
The machine has 2 cores: 2 jobs can at best halve the time.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

RATE = 30.0
GESTURES = ["G1", "G2", "G3", "G4", "G5", "G6", "G8", "G11"]


# --- synthetic JIGSAWS ----------------------------------------------------------------

def _trajectory(rng: np.random.Generator, n: int) -> tuple[np.ndarray, list[tuple[int, int, str]]]:
    """76 JIGSAWS columns for ``n`` frames, and its gesture segments (1-based inclusive, as in the release)."""
    t = np.arange(n) / RATE
    k = int(rng.integers(3, 7))
    even = np.linspace(3, n - 2, k + 1)
    jitter = rng.uniform(-0.25, 0.25, size=k + 1) * (even[1] - even[0])
    jitter[[0, -1]] = 0
    bounds = np.round(even + jitter).astype(int)  # segments of at least half the mean length
    segs = [(int(bounds[i]) + 1, int(bounds[i + 1]), str(rng.choice(GESTURES))) for i in range(k)]
    cols = []
    for arm in range(4):
        f = rng.uniform(0.1, 0.4, size=3)
        ph = rng.uniform(0, 2 * np.pi, size=3)
        amp = rng.uniform(0.005, 0.03, size=3)
        pos = 0.05 * arm + amp * np.sin(2 * np.pi * f * t[:, None] + ph)
        vel = amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t[:, None] + ph)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = 0.4 * np.sin(2 * np.pi * 0.2 * t + arm)
        kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(ang)[:, None, None] * kx + (1 - np.cos(ang))[:, None, None] * (kx @ kx)
        w = axis * (0.4 * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t + arm))[:, None]
        grip = 0.3 * np.sin(2 * np.pi * 0.5 * t + arm)
        cols.append(np.column_stack([pos, rot.reshape(n, 9), vel, w, grip]))
    return np.hstack(cols), segs


def make_jigsaws(root: Path, demos: int, templates: int = 64, seed: int = 7) -> int:
    """``demos`` trials in ``root/Suturing`` (each one of ``templates`` distinct motions); returns bytes."""
    rng = np.random.default_rng(seed)
    kin = root / "Suturing" / "kinematics" / "AllGestures"
    tr = root / "Suturing" / "transcriptions"
    kin.mkdir(parents=True)
    tr.mkdir(parents=True)
    texts = []
    for _ in range(templates):
        data, segs = _trajectory(rng, int(rng.integers(60, 150)))
        body = "\n".join("".join(f"{v:15.8f}" for v in row) for row in data) + "\n"
        texts.append((body.encode(), "".join(f"{s} {e} {g} \r\n" for s, e, g in segs).encode()))
    total = 0
    for i in range(demos):
        name = f"Suturing_{chr(65 + i // 1000 % 26)}{i % 1000:03d}" if demos <= 26000 else f"Suturing_{i:06d}"
        k, g = texts[i % templates]
        (kin / f"{name}.txt").write_bytes(k)
        (tr / f"{name}.txt").write_bytes(g)
        total += len(k) + len(g)
    (root / "Suturing" / "meta_file_Suturing.txt").write_text("")
    return total


# --- synthetic RLDS -------------------------------------------------------------------

def make_rlds(root: Path, gigabytes: float, episodes_per_shard: int = 24, steps: int = 100) -> tuple[int, int]:
    """A TFDS dataset of at least ``gigabytes`` GB: copies of one shard of JPEG-frame episodes."""
    import cv2

    from surgcli.formats import rlds

    rng = np.random.default_rng(11)
    eps = []
    for e in range(episodes_per_shard):
        a = rng.normal(size=(steps, 4)).astype(np.float32)
        s = np.cumsum(a, axis=0).astype(np.float32)
        frames = []
        for _ in range(steps):
            img = rng.integers(0, 256, size=(96, 96, 3), dtype=np.uint8)
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
            frames.append(buf.tobytes())
        eps.append({"steps": {"observation": {"state": s, "image": frames}, "action": a,
                              "language_instruction": [f"suture {e}"] * steps,
                              "is_first": np.arange(steps) == 0, "is_last": np.arange(steps) == steps - 1},
                    "episode_metadata": {"episode_id": e}})
    one = root.parent / "one-shard"
    rlds.write_dataset(one, "synth", {"train": eps}, shards=1, image_shape=(96, 96, 3))
    shard = next(one.glob("*.tfrecord-*"))
    size = shard.stat().st_size
    k = int(np.ceil(gigabytes * 1e9 / size))
    root.mkdir(parents=True)
    for i in range(k):
        shutil.copyfile(shard, root / f"synth-train.tfrecord-{i:05d}-of-{k:05d}")
    shutil.copyfile(one / "features.json", root / "features.json")
    info = json.loads((one / "dataset_info.json").read_text())
    info["splits"][0]["shardLengths"] = [str(episodes_per_shard)] * k
    info["splits"][0]["numBytes"] = str(size * k)
    (root / "dataset_info.json").write_text(json.dumps(info, indent=2))
    shutil.rmtree(one)
    return size * k, k * episodes_per_shard


def peak_rss_mb(code: str) -> tuple[float, float]:
    """Run ``code`` in a fresh Python; return (its peak RSS in MB, wall seconds).

    The peak is the child's own ``VmHWM`` (reset by ``exec``, unlike
    ``ru_maxrss``, which would count this process's pages copied by ``fork``).
    """
    code += "\n    print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1])"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                       text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"child failed ({r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return int(r.stdout.split()[-1]) / 1024.0, wall


# --- timing ---------------------------------------------------------------------------

def burn(n: int) -> int:
    """Pure-Python CPU work (the reference of what 2 processes can gain on this machine now)."""
    s = 0
    for i in range(n):
        s += i * i
    return s


def reference_speedup() -> tuple[float, float]:
    """Wall time of 16 equal CPU-bound items at 1 and 2 jobs (another load on the cores shows here)."""
    from surgcli.parallel import Execution, map_items

    items = [2_000_000] * 16
    one = timed(lambda: map_items(burn, items, Execution(jobs=1)))
    two = timed(lambda: map_items(burn, items, Execution(jobs=2)))
    return one, two

def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def timed_cpu(fn) -> tuple[float, float]:
    """Wall seconds and this process's CPU seconds (with workers: the serial share left in it)."""
    c0 = time.process_time()
    wall = timed(fn)
    return wall, time.process_time() - c0


def _slices(path: Path, n: int = 8192):
    """The rows of a Parquet file as tables of exactly ``n`` rows (the last shorter), streamed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf: list = []
    have = 0
    for batch in pq.ParquetFile(path).iter_batches(batch_size=n):
        buf.append(batch)
        have += batch.num_rows
        while have >= n:
            t = pa.Table.from_batches(buf)
            yield t.slice(0, n)
            rest = t.slice(n)
            buf, have = rest.to_batches(), rest.num_rows
    if have:
        yield pa.Table.from_batches(buf)


def same_parquet(a: Path, b: Path) -> bool:
    """Same metadata and the same rows, compared a slice at a time (bounded memory)."""
    import itertools

    from surgcli.partitioned import read_meta

    if read_meta(a) != read_meta(b):
        return False
    for x, y in itertools.zip_longest(_slices(a), _slices(b)):
        if x is None or y is None or not x.equals(y):
            return False
    return True


def copies(src: Path, dest: Path, k: int) -> int:
    """Write ``src`` (a demonstrations table) ``k`` times over into ``dest``, demo ids suffixed; returns rows."""
    from surgcli import partitioned, schema

    meta = partitioned.read_meta(src)
    demos_meta = meta.get("demos") or {}
    out_meta = {**meta, "demos": {f"{d}_c{c}": v for c in range(k) for d, v in demos_meta.items()}}
    with partitioned.TableWriter(dest) as w:
        for c in range(k):
            for demo, rows in partitioned.iter_demos(src):
                rows = rows.assign(demo=f"{demo}_c{c}")
                w.write(schema.to_arrow(rows, {**meta, "demos": {}}, dest))
        w.close(out_meta)
        n = w.rows
    return n


def memory_section(work: Path, base: Path, k: int) -> None:
    """Peak RSS of segment and learn-dmp, streamed and whole-table, on ``base`` and on ``k`` copies of it."""
    import pyarrow.parquet as pq

    big = work / f"demos-x{k}.parquet"
    copies(base, big, k)
    head = ("import logging; logging.getLogger('surgcli').setLevel(logging.WARNING)\n"
            "from surgcli import schema, tables\nfrom surgcli.dmp import fit_actions, learn_dmp\n"
            "from surgcli.segmentation import segment, segment_file\nif __name__ == '__main__':\n    ")
    print(f"\n{'peak RSS, MB':<34} {'demos':>6} {'rows':>8} {'table MB':>9} {'streamed':>9} {'whole':>7}"
          f"  same output")
    for table in (base, big):
        rows = pq.ParquetFile(table).metadata.num_rows
        ncol = len(pq.read_schema(table).names)
        mb = rows * ncol * 8 / 1e6  # float64 columns in memory, roughly
        n_demos = len(schema_demos(table))
        segs = work / f"segs-{table.stem}.parquet"
        whole_segs = work / f"segs-whole-{table.stem}.parquet"
        stream_code = f"segment_file({str(table)!r}, {str(segs)!r}, method='motion')"
        whole_code = (f"t = tables.read_table({str(table)!r}); s = segment(t.df, 'motion'); "
                      f"tables.write_table(s, {{'kind': 'segments', 'source': {{'demonstrations': {str(table)!r}, "
                      f"'method': 'motion'}}}}, {str(whole_segs)!r})")
        rs, _ = peak_rss_mb(head + stream_code)
        rw, _ = peak_rss_mb(head + whole_code)
        import pandas as pd

        same = pd.read_parquet(segs).equals(pd.read_parquet(whole_segs))
        print(f"{'segment --method motion':<34} {n_demos:6d} {rows:8d} {mb:9.0f} {rs:9.0f} {rw:7.0f}  "
              f"{'yes' if same else 'NO'}")
        lib, whole_lib = work / f"lib-{table.stem}.json", work / f"lib-whole-{table.stem}.json"
        stream_code = f"learn_dmp({str(table)!r}, {str(segs)!r}, {str(lib)!r}, arm='psmr')"
        whole_code = (f"t = tables.read_table({str(table)!r}); s = tables.read_table({str(segs)!r}); "
                      f"lib = fit_actions(t.df, s.df, arm='psmr'); "
                      f"lib.meta = {{'demonstrations': {str(table)!r}, 'segments': {str(segs)!r}}}; "
                      f"from surgcli.library import write_library; write_library(lib, {str(whole_lib)!r})")
        rs, _ = peak_rss_mb(head + stream_code)
        rw, _ = peak_rss_mb(head + whole_code)
        same = lib.read_bytes() == whole_lib.read_bytes()
        print(f"{'learn-dmp --arm psmr':<34} {n_demos:6d} {rows:8d} {mb:9.0f} {rs:9.0f} {rw:7.0f}  "
              f"{'yes' if same else 'NO'}")
    print("(streamed: the commands, a chunk of 64 demos at a time; whole: the table read into memory first. "
          "'table MB' is rows x columns x 8 bytes. learn-dmp keeps the library it writes: ~5 kB an action)")
    big.unlink()


def schema_demos(path: Path) -> list[str]:
    from surgcli import partitioned

    return list((partitioned.read_meta(path).get("demos") or {}).keys())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=int, default=2000)
    ap.add_argument("--rlds-gb", type=float, default=2.0)
    ap.add_argument("--memory-copies", type=int, default=4,
                    help="the larger table of the memory section: this many copies of the ingested one")
    ap.add_argument("--no-dask", action="store_true", help="skip the LocalCluster runs")
    ap.add_argument("--no-baseline", action="store_true", help="skip the in-memory RLDS ingest")
    ap.add_argument("--keep", type=Path, help="work in this folder and keep it")
    args = ap.parse_args()

    import logging

    from surgcli import schema, tables
    from surgcli.dmp import learn_dmp
    from surgcli.ingest import ingest_to
    from surgcli.parallel import Execution
    from surgcli.segmentation import segment

    logging.getLogger("surgcli").setLevel(logging.WARNING)  # 2 notes per demo otherwise
    work = args.keep or Path(tempfile.mkdtemp(prefix="surg-scale-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        src = work / "jigsaws"
        if src.exists():
            shutil.rmtree(src)
        t = timed(lambda: make_jigsaws(src, args.demos))
        size = sum(p.stat().st_size for p in src.rglob("*.txt"))
        print(f"synthetic JIGSAWS: {args.demos} demos, {size / 1e6:.0f} MB of text (made in {t:.1f} s)")

        cluster = None
        if not args.no_dask:
            try:
                from distributed import LocalCluster

                cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
            except ImportError:
                print("dask.distributed is not installed (pip install 'surgcli[dask]'): no cluster runs")
        runs: list[tuple[str, dict]] = [("1 job", {"execution": Execution(jobs=1)}),
                                        ("2 jobs", {"execution": Execution(jobs=2)})]
        if cluster is not None:
            runs.append(("Dask 2 workers", {"execution": Execution(scheduler=cluster.scheduler_address)}))

        rows = []
        base = work / "demos-1.parquet"
        for label, kw in runs:
            out = work / f"demos-{label.split()[0]}.parquet"
            sec, cpu = timed_cpu(lambda kw=kw, out=out: ingest_to([src], out, **kw))
            rows.append(("ingest", label, sec, cpu, "yes" if out == base or same_parquet(base, out) else "NO"))
        demos = tables.read_table(base)
        n_rows = len(demos.df)
        segs = segment(demos.df, "annotations")
        seg_path = work / "segments.parquet"
        tables.write_table(segs, schema.new_metadata("segments"), seg_path)
        del demos
        lib1 = work / "lib-1.parquet"
        for label, kw in runs:
            out = work / f"lib-{label.split()[0]}.parquet"
            sec, cpu = timed_cpu(lambda kw=kw, out=out: learn_dmp(base, seg_path, out, arm="psmr", **kw))
            rows.append(("learn-dmp", label, sec, cpu, "yes" if out.read_bytes() == lib1.read_bytes() else "NO"))
        if cluster is not None:
            cluster.close()
        from surgcli.library import read_library

        n_actions = len(read_library(lib1).actions)
        print(f"  ingest: {n_rows} rows; learn-dmp --arm psmr: {n_actions} actions (one per gesture segment), "
              "written as a Parquet library")
        one, two = reference_speedup()
        print(f"  reference, 16 CPU-bound pure-Python items: 1 job {one:.2f} s, 2 jobs {two:.2f} s = "
              f"{one / two:.2f}x (what 2 jobs can gain on this machine right now)")
        print(f"\n{'command':<10} {'run':<16} {'wall s':>8} {'speed-up':>9} {'main CPU s':>11}  same output as 1 job")
        first: dict[str, Any] = {}
        for cmd, label, sec, cpu, same in rows:
            first.setdefault(cmd, sec)
            print(f"{cmd:<10} {label:<16} {sec:8.2f} {first[cmd] / sec:8.2f}x {cpu:11.2f}  {same}")

        # --- bounded memory of segment and learn-dmp ------------------------------------
        memory_section(work, base, args.memory_copies)

        # --- bounded memory on a large RLDS dataset -------------------------------------
        rl = work / "rlds" / "synth" / "1.0.0"
        if rl.parent.exists():
            shutil.rmtree(rl.parent)
        t = timed(lambda: make_rlds(rl, args.rlds_gb))
        nbytes = sum(p.stat().st_size for p in rl.iterdir())
        shards = len(list(rl.glob("*.tfrecord-*")))
        print(f"\nsynthetic RLDS: {nbytes / 1e9:.2f} GB in {shards} shards of 24 episodes x 100 steps "
              f"(96x96 JPEG frames), made in {t:.1f} s")
        print(f"{'ingest of the RLDS dataset':<52} {'peak RSS MB':>11} {'wall s':>8}  output")
        cases = [
            ("streamed, frames skipped (default)", f"ingest_to([{str(rl)!r}], {str(work / 'r-skip.parquet')!r})",
             work / "r-skip.parquet"),
            ("streamed, frames embedded (--images embed)",
             f"ingest_to([{str(rl)!r}], {str(work / 'r-embed.parquet')!r}, images='embed')", work / "r-embed.parquet"),
        ]
        if not args.no_baseline:
            cases.append(("in memory: ingest() then write_table, embedded",
                          f"t = ingest([{str(rl)!r}], images='embed'); "
                          f"write_table(t.df, t.meta, {str(work / 'r-mem.parquet')!r})", work / "r-mem.parquet"))
        head = ("import logging; logging.getLogger('surgcli').setLevel(logging.WARNING)\n"
                "from surgcli.ingest import ingest, ingest_to\n"
                "from surgcli.tables import write_table\nif __name__ == '__main__':\n    ")
        for label, code, out in cases:
            rss, wall = peak_rss_mb(head + code)
            note = " (target < 500 MB)" if label.startswith("streamed") else ""
            print(f"{label:<52} {rss:11.0f} {wall:8.1f}  {out.stat().st_size / 1e9:.2f} GB{note}")
            if out.name != "r-skip.parquet":
                if out.name == "r-embed.parquet":
                    continue
                print(f"{'':<52} same table as streamed 1 job: "
                      f"{'yes' if same_parquet(work / 'r-embed.parquet', out) else 'NO'}")
            if out.name not in ("r-embed.parquet",):
                out.unlink()
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
