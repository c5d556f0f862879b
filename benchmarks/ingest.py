"""JIGSAWS ingest throughput next to numpy.loadtxt and pandas.read_csv, and `surg --help` start-up.

Run: ``python benchmarks/ingest.py [JIGSAWS_ROOT]`` (default ``../shared/data/jigsaws``, else
``sample_data/jigsaws``). Prints MB/s and ratios; asserts nothing.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from surgcli.formats.jigsaws import columns_from_kinematics, parse_kinematics  # noqa: E402
from surgcli.ingest import ingest  # noqa: E402


def best(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO.parent / "shared" / "data" / "jigsaws"
    if not root.is_dir():
        root = REPO / "sample_data" / "jigsaws"
    files = sorted(root.glob("*/kinematics/AllGestures/*.txt"))
    mb = sum(f.stat().st_size for f in files) / 1e6
    print(f"JIGSAWS kinematics: {len(files)} files, {mb:.1f} MB, from {root}")
    t_surg_parse = best(lambda: [parse_kinematics(f.read_bytes(), f) for f in files])
    t_loadtxt = best(lambda: [np.loadtxt(f) for f in files])
    t_pandas = best(lambda: [pd.read_csv(f, sep=r"\s+", header=None).to_numpy() for f in files])
    t_full = best(lambda: ingest([root]), repeat=3)
    t_cols = best(lambda: [columns_from_kinematics(np.loadtxt(f)) for f in files])
    rows = [("surgcli parse (strict, 76-column check)", t_surg_parse),
            ("numpy.loadtxt", t_loadtxt),
            ('pandas.read_csv(sep=r"\\s+")', t_pandas),
            ("loadtxt + quaternions (no labels, no checks)", t_cols),
            ("surgcli ingest (parse, quaternions, labels, meta)", t_full)]
    print(f"{'':52s} {'time':>9s} {'MB/s':>8s} {'vs loadtxt':>11s}")
    for name, t in rows:
        print(f"{name:52s} {t * 1e3:7.1f}ms {mb / t:8.1f} {t / t_loadtxt:10.2f}x")
    # start-up of `surg --help`, in a fresh interpreter each time
    surg = [sys.executable, "-m", "surgcli", "--help"]
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run(surg, capture_output=True, check=True)
        runs.append(time.perf_counter() - t0)
    t_py = best(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), repeat=5)
    print(f"`surg --help` start-up: best {min(runs) * 1e3:.0f} ms (bare python: {t_py * 1e3:.0f} ms); target < 250 ms")


if __name__ == "__main__":
    main()
