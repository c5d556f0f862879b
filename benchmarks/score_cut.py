"""score-cut on masks: the raster computation against the exact polygon union, in one run.

Both give the same areas (tests/test_scoring.py checks it to 1e-6 mm²). The polygon route
builds the union of the mask's pixel squares with shapely and intersects it with C_I and C_O;
the raster route (what ``surg score-cut`` does for images) sums each piece pixel's coverage of
C_I and C_O, intersecting only the pixels the circles cross. Workloads: a clean disk and the
same disk with 1 % of its pixels dropped (a noisy segmentation: thousands of holes), at
10 and 50 px/mm.

Printed: seconds per route, their ratio (polygon / raster), and the difference in Q. ``score_mask``'s
``method="auto"`` picks the polygon for clean masks and the raster for noisy ones.
Run: ``.venv/bin/python benchmarks/score_cut.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from surgcli.scoring import Pattern, piece_from_mask, score_mask, score_piece  # noqa: E402


def disk(px_per_mm: int, holes: float, seed: int = 0) -> tuple[np.ndarray, float]:
    n = 80 * px_per_mm
    yy, xx = np.mgrid[0:n, 0:n]
    c = n / 2
    m = (xx - c - 3 * px_per_mm) ** 2 + (yy - c) ** 2 <= (25 * px_per_mm) ** 2
    if holes:
        m &= np.random.default_rng(seed).random(m.shape) > holes
    return m, 1e-3 / px_per_mm


def main() -> None:
    print(f"{'mask':<28}{'raster s':>10}{'polygon s':>11}{'ratio':>8}{'|dQ|':>10}")
    for ppm in (10, 50):
        for holes in (0.0, 0.01):
            m, scale = disk(ppm, holes)
            label = f"{m.shape[0]}^2 px, {'1 % holes' if holes else 'clean'}"
            pat = Pattern((m.shape[1] / 2 * scale, m.shape[0] / 2 * scale))
            t0 = time.perf_counter()
            a = score_mask(m, scale, pat, method="raster")
            t1 = time.perf_counter()
            b = score_piece(piece_from_mask(m, scale), pat)
            t2 = time.perf_counter()
            print(f"{label:<28}{t1 - t0:>10.3f}{t2 - t1:>11.3f}{(t2 - t1) / (t1 - t0):>8.1f}"
                  f"{abs(a.q_raw - b.q_raw):>10.2e}")


if __name__ == "__main__":
    main()
