"""Stereo video pairs for the sample JIGSAWS trials (``sample_data/lerobot/video``).

One ``<trial>_capture1.avi`` (left) and ``<trial>_capture2.avi`` (right) per
trial of ``sample_data/jigsaws`` (made by ``scripts/sample/jigsaws.py``), in
the JIGSAWS naming, so ``surg ingest sample_data/lerobot/video --format
stereo-video`` gives a frames table that joins the sample demonstrations, and
``surg export --frames`` can put the video into a LeRobot dataset.

Frames are 32x24 and flat-coloured with a closed-form colour, so a decoded
frame can be checked against the truth: frame ``k`` of trial number ``i``
(in name order) has RGB ``((40 + 5 k) mod 200, 60 + 40 i, 90)`` on the left
and ``((40 + 5 k) mod 200, 60 + 40 i, 170)`` on the right.
``GROUND_TRUTH.json`` holds the formula and the frame counts.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

W, H = 32, 24
RATE = 30.0


def colour(k: int, i: int, side: str) -> tuple[int, int, int]:
    """RGB of frame ``k`` of trial ``i`` on ``side`` (``left`` or ``right``)."""
    return ((40 + 5 * k) % 200, 60 + 40 * i, 90 if side == "left" else 170)


def make(out: Path) -> None:
    import cv2

    kin = out / "jigsaws" / "Suturing" / "kinematics" / "AllGestures"
    trials = sorted(p.stem for p in kin.glob("*.txt"))
    if not trials:
        raise SystemExit(f"{kin}: no sample JIGSAWS trials (run scripts/sample/jigsaws.py first)")
    vid = out / "lerobot" / "video"
    vid.mkdir(parents=True, exist_ok=True)
    counts = {}
    for i, trial in enumerate(trials):
        n = sum(1 for line in (kin / f"{trial}.txt").read_text().splitlines() if line.strip())
        counts[trial] = n
        for cap, side in (("capture1", "left"), ("capture2", "right")):
            path = vid / f"{trial}_{cap}.avi"
            w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), RATE, (W, H))
            if not w.isOpened():
                raise SystemExit(f"{path}: OpenCV cannot write an FFV1 AVI")
            for k in range(n):
                r, g, b = colour(k, i, side)
                w.write(np.full((H, W, 3), (b, g, r), dtype=np.uint8))
            w.release()
    truth = {
        "about": "stereo video pairs for sample_data/jigsaws, made by scripts/sample/lerobot.py",
        "size": [W, H], "rate_hz": RATE, "codec": "FFV1 (lossless)",
        "colour": "frame k of trial number i (name order): RGB ((40 + 5k) mod 200, 60 + 40 i, 90) left, "
                  "((40 + 5k) mod 200, 60 + 40 i, 170) right",
        "trials": {t: {"index": i, "frames": counts[t]} for i, t in enumerate(trials)},
    }
    (out / "lerobot" / "GROUND_TRUTH.json").write_text(json.dumps(truth, indent=1) + "\n")
