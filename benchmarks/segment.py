"""`surg segment`: throughput (segments/s) and motion quality against JIGSAWS transcriptions.

1. Throughput of each method on the whole sample (``sample_data/jigsaws`` for
   annotations and motion, ``sample_data/segment/clamp.parquet`` for phases),
   and of motion on the real JIGSAWS trials.
2. The quality table of docs/segmentation.md: boundary precision / recall / F1
   at ±15 frames of ``--method motion`` (defaults) against the transcriptions,
   for every JIGSAWS trial in ``../shared/data/jigsaws`` with kinematics and a
   transcription, next to a naive detector (speed minima + gripper-level
   crossings) and, when ``ruptures`` is installed (the ``bench`` extra), a
   PELT change-point detector (``jump=1``) on the same features.

Run: ``python benchmarks/segment.py [JIGSAWS_ROOT]``. Prints numbers and ratios; asserts nothing.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from surgcli.evaluation.segments import boundaries, evaluate_segments, match_boundaries
from surgcli.ingest import ingest
from surgcli.segmentation import segment
from surgcli.tables import read_table

REPO = Path(__file__).resolve().parents[1]
#: The trials the motion defaults were chosen on (docs/segmentation.md); the others are held out.
TUNING = ("Suturing_B002", "Knot_Tying_B001")
TOLERANCE = 15


def _shared_jigsaws() -> Path | None:
    if len(sys.argv) > 1:
        return Path(sys.argv[1])
    env = os.environ.get("SURG_SHARED_DATA")
    bases = ([Path(env)] if env else []) + [REPO.parent / "shared" / "data", REPO.parent.parent / "shared" / "data"]
    for base in bases:
        if (base / "jigsaws").is_dir():
            return base / "jigsaws"
    return None


def _rate(fn, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def throughput() -> None:
    sample = ingest([REPO / "sample_data" / "jigsaws"]).df
    clamp = read_table(REPO / "sample_data" / "segment" / "clamp.parquet").df
    rows: list[tuple[str, pd.DataFrame, dict[str, Any]]] = [
        ("annotations", sample, {}), ("motion", sample, {}), ("phases", clamp, {"gripper": "state_3"})]
    root = _shared_jigsaws()
    if root is not None:
        rows.append(("motion (real JIGSAWS)", ingest([root]).df, {}))
    print(f"{'method':24s} {'frames':>7s} {'segments':>8s} {'time ms':>8s} {'segments/s':>11s} {'frames/s':>10s}")
    for name, df, kw in rows:
        method = name.split()[0]
        n = len(segment(df, method, **kw))
        dt = _rate(lambda df=df, method=method, kw=kw: segment(df, method, **kw))
        print(f"{name:24s} {len(df):7d} {n:8d} {dt * 1e3:8.1f} {n / dt:11.0f} {len(df) / dt:10.0f}")


# --- the naive baseline and a change-point peer --------------------------------------

def naive_boundaries(g, sigma_s: float = 0.5, level: float = -0.5) -> np.ndarray:
    """Local minima of each PSM's smoothed speed, plus each PSM jaw's crossings of ``level`` (rad)."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    out: list[int] = []
    for arm in ("psml", "psmr"):
        v = np.linalg.norm(g[[f"{arm}_vx", f"{arm}_vy", f"{arm}_vz"]].to_numpy(), axis=1)
        out += find_peaks(-gaussian_filter1d(v, sigma_s * 30))[0].tolist()
        jaw = g[f"{arm}_jaw"].to_numpy()
        out += (np.flatnonzero(np.diff(np.sign(jaw - level)) != 0) + 1).tolist()
    return np.array(sorted(set(out)), dtype=np.int64)


def pelt_boundaries(g, pen: float = 100.0, min_size_s: float = 2.5) -> np.ndarray:
    """ruptures PELT (l2 cost, jump=1) on the scaled PSM velocities and jaw angles."""
    import ruptures

    x = np.hstack([np.hstack([g[[f"{a}_vx", f"{a}_vy", f"{a}_vz"]].to_numpy() / 0.02,
                              g[[f"{a}_jaw"]].to_numpy() / 0.5]) for a in ("psml", "psmr")])
    bk = ruptures.Pelt(model="l2", min_size=int(min_size_s * 30), jump=1).fit(x).predict(pen=pen)
    return np.array(bk[:-1], dtype=np.int64)


def _prf(pred: np.ndarray, gt: np.ndarray) -> tuple[float, float, float]:
    pred = pred[(pred > 0)]
    m = match_boundaries(np.sort(pred), gt, TOLERANCE)
    p = m / len(pred) if len(pred) else 0.0
    r = m / len(gt) if len(gt) else 0.0
    return p, r, (2 * p * r / (p + r) if m else 0.0)


def quality() -> None:
    root = _shared_jigsaws()
    if root is None:
        print("\nquality: ../shared/data/jigsaws not found; skipped")
        return
    demos = ingest([root]).df
    gt = segment(demos, "annotations")
    t0 = time.perf_counter()
    pred = segment(demos, "motion")
    t_motion = time.perf_counter() - t0
    ours = {d["demo"]: d for d in evaluate_segments(pred, gt, tolerance=TOLERANCE)["per_demo"]}
    try:
        import ruptures  # noqa: F401
        have_rpt = True
    except ImportError:
        have_rpt = False
    cols = ["motion P", "R", "F1", "naive P", "R", "F1"] + (["PELT F1"] if have_rpt else [])
    print(f"\nboundary quality at ±{TOLERANCE} frames against the transcriptions ({root})")
    print(f"{'trial':18s} {'set':8s} {'gt':>3s} {'pred':>4s} " + " ".join(f"{c:>8s}" for c in cols))
    means: dict[str, list[float]] = {"ours": [], "naive": [], "pelt": []}
    t_pelt = 0.0
    for d in ours:
        g = demos[demos["demo"] == d].reset_index(drop=True)
        segs = gt[gt["demo"] == d]
        gb = boundaries(list(zip(segs["start"], segs["stop"], segs["label"], strict=True)))
        npred = int((pred["demo"] == d).sum()) - 1
        o = ours[d]
        nv = _prf(naive_boundaries(g), gb)
        vals = [o["boundary_precision"], o["boundary_recall"], o["boundary_f1"], *nv]
        means["ours"].append(o["boundary_f1"])
        means["naive"].append(nv[2])
        if have_rpt:
            t1 = time.perf_counter()
            pe = _prf(pelt_boundaries(g), gb)
            t_pelt += time.perf_counter() - t1
            vals.append(pe[2])
            means["pelt"].append(pe[2])
        tag = "tuning" if d in TUNING else "held-out"
        print(f"{d:18s} {tag:8s} {len(gb):3d} {npred:4d} " + " ".join(f"{v:8.3f}" for v in vals))
    line = f"{'mean':18s} {'':8s} {'':3s} {'':4s} {'':8s} {'':8s} {np.mean(means['ours']):8.3f} "
    line += f"{'':8s} {'':8s} {np.mean(means['naive']):8.3f}"
    if have_rpt:
        line += f" {np.mean(means['pelt']):8.3f}"
    print(line)
    held = [ours[d]["boundary_f1"] for d in ours if d not in TUNING]
    print(f"held-out mean motion F1 {np.mean(held):.3f}; motion / naive F1 = "
          f"{np.mean(means['ours']) / max(float(np.mean(means['naive'])), 1e-9):.2f}x")
    if have_rpt:
        print(f"motion / PELT F1 = {np.mean(means['ours']) / max(float(np.mean(means['pelt'])), 1e-9):.2f}x; "
              f"time motion {t_motion:.2f} s (all {demos['demo'].nunique()} trials) vs PELT {t_pelt:.2f} s "
              f"(labelled trials only) = {t_pelt / max(t_motion, 1e-9):.0f}x slower")
    else:
        print("(ruptures not installed: `pip install -e '.[bench]'` adds the PELT column)")


if __name__ == "__main__":
    logging.disable(logging.WARNING)
    throughput()
    quality()
