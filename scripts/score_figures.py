"""Make the README's figures (docs/img/) from sample_data/ with the ``surg`` commands of the tour.

Usage: ``python scripts/score_figures.py [OUT_DIR]`` (default ``docs/img``); ``make figures`` runs it.
Each figure is made exactly as the README shows: ``surg plot`` for the three kinds
(trajectories with segments, a DMP rollout over its demonstration, a scored cut) and
``surg score-cut --overlay`` for the overlay picture.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
S = "sample_data/score"


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    surg = shutil.which("surg", path=str(Path(sys.executable).parent)) or "surg"
    with tempfile.TemporaryDirectory() as tmp:
        lib, roll = f"{tmp}/actions.json", f"{tmp}/rollout.parquet"
        steps = [
            ["plot", "trajectories", f"{S}/demos.parquet", f"{S}/segments.parquet", "-o",
             str(out / "plot_trajectories.png")],
            ["learn-dmp", f"{S}/demos.parquet", f"{S}/segments.parquet", "-o", lib],
            ["rollout", lib, "--action", "pick_place_01/2", "--goal", "-0.01,0.035,-0.105", "-o", roll],
            ["plot", "rollout", roll, f"{S}/demos.parquet", f"{S}/segments.parquet", "-o",
             str(out / "plot_rollout.png")],
            ["plot", "score-cut", f"{S}/cuts/cut_wavy.csv", "--center", "0,0", "-o", str(out / "plot_score_cut.png")],
            ["score-cut", f"{S}/cuts/photo_offset3.jpg", "--scale", "0.000125", "--center", "0.03,0.03",
             "--hsv-low", "0,0,150", "--hsv-high", "179,70,255", "--overlay", str(out / "score_cut_overlay.jpg")],
        ]
        for args in steps:
            print("surg", " ".join(args), file=sys.stderr)
            subprocess.run([surg, *args], cwd=REPO, check=True, stdout=subprocess.DEVNULL)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "img")
