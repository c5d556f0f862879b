"""Needle pairs per second at 1280×960, end to end with JPEG decoding, next to the floor.

The floor is what any HSV tracker must do: decode both JPEGs and threshold them
in HSV. End to end adds point rectification, the RANSAC ellipses, stroke
centres, triangulation and the plane + circle fit (``surgcli.stereo.needle_pose``).
Both run on one thread and on two (OpenCV releases the GIL). Target: ≥ 30
pairs/s on 2 cores.

Run: ``python benchmarks/stereo.py``.
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from surgcli.stereo import Rectifier, needle_pose  # noqa: E402
from surgcli.vision import PRESETS, hsv_mask  # noqa: E402
from tests import stereo_render as sr  # noqa: E402

N_PAIRS = 24
ROUNDS = 5


def make_pairs(rig: sr.Rig) -> list[tuple[bytes, bytes]]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(N_PAIRS):
        nd = sr.Needle(center=np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.015, 0.015), rng.uniform(0.2, 0.3)]),
                       normal=sr.tilt_normal(rng.uniform(-40, 40), rng.uniform(-40, 40)),
                       start_deg=rng.uniform(0, 360), spin_deg=rng.uniform(0, 360))
        a, b = sr.render(rig, [nd], seed=k)
        left, right = (cv2.imencode(".jpg", im, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes() for im in (a, b))
        out.append((left, right))
    return out


def _decode(buf: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(buf, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("benchmark image did not decode")
    return np.asarray(img)


def floor(pair: tuple[bytes, bytes]) -> int:
    n = 0
    for buf in pair:
        n += cv2.countNonZero(hsv_mask(_decode(buf), *PRESETS["green-needle"]))
    return n


def end_to_end(pair: tuple[bytes, bytes], rect: Rectifier) -> float:
    pose = needle_pose(_decode(pair[0]), _decode(pair[1]), rect, *PRESETS["green-needle"])
    return pose.radius


def cpu_ms(fn, pairs) -> float:
    """CPU time per pair (all threads of this process), ms: insensitive to other jobs' load."""
    best = np.inf
    for _ in range(ROUNDS):
        t0 = time.process_time()
        for p in pairs:
            fn(p)
        best = min(best, (time.process_time() - t0) / len(pairs) * 1000)
    return float(best)


def rate(fn, pairs, threads: int) -> float:
    best = 0.0
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        if threads == 1:
            for p in pairs:
                fn(p)
        else:
            n = cv2.getNumThreads()
            cv2.setNumThreads(1)  # as surgcli.stereo.triangulate_frames does for --jobs > 1
            try:
                with ThreadPoolExecutor(threads) as ex:
                    list(ex.map(fn, pairs))
            finally:
                cv2.setNumThreads(n)
        best = max(best, len(pairs) / (time.perf_counter() - t0))
    return best


def main() -> None:
    rig = sr.default_rig(size=(1280, 960))
    rect = Rectifier(rig.calibration())
    pairs = make_pairs(rig)
    size_kb = np.mean([len(a) + len(b) for a, b in pairs]) / 1024
    print(f"stereo needle benchmark: {N_PAIRS} pairs, 1280×960 JPEG ({size_kb:.0f} KiB per pair), "
          f"{os.cpu_count()} CPUs, OpenCV {cv2.__version__}")
    e2e = lambda p: end_to_end(p, rect)  # noqa: E731
    e2e(pairs[0])
    rows = []
    for threads in (1, 2):
        f = rate(floor, pairs, threads)
        e = rate(e2e, pairs, threads)
        rows.append((threads, f, e))
    print(f"{'threads':>8} {'floor (decode+HSV) pairs/s':>28} {'end to end pairs/s':>20} {'end/floor':>10}")
    for threads, f, e in rows:
        print(f"{threads:>8} {f:>28.1f} {e:>20.1f} {e / f:>10.2f}")
    cf, ce = cpu_ms(floor, pairs), cpu_ms(e2e, pairs)
    print(f"CPU time per pair: floor {cf:.1f} ms, end to end {ce:.1f} ms (ratio {cf / ce:.2f}); "
          f"two busy cores give at most {2000 / ce:.0f} pairs/s end to end")
    best = max(e for _, _, e in rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"target ≥ 30 pairs/s on 2 cores: wall clock {'met' if best >= 30 else 'NOT met'} ({best:.1f} pairs/s, "
          f"load average {load:.1f} on {os.cpu_count()} CPUs)")


if __name__ == "__main__":
    main()
