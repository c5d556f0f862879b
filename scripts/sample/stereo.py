"""Sample stereo data: a calibration, rendered pairs with known poses, PnP points.

Writes ``out/stereo/``:

* ``calib.yaml`` — OpenCV FileStorage stereo calibration of the synthetic rig
  (640×480, distortion, right camera 60 mm to the right and toed in 3°);
* ``needle/left.jpg``, ``needle/right.jpg`` — a green half-circle needle;
* ``ring/left.jpg``, ``ring/right.jpg`` — a dark pattern ring on white gauze;
* ``targets/left.jpg``, ``targets/right.jpg`` — red targets on a tan tissue patch;
* ``seq/left/000.jpg …``, ``seq/right/…`` — four frames of a moving needle;
* ``boards/left01.jpg …``, ``boards/right01.jpg …`` — six chessboard pairs (9×6 inner corners,
  15 mm squares) for ``surg calibrate-stereo``;
* ``pnp_points.csv`` — tool-tip points (robot base frame, m) and their left pixels;
* ``truth.json`` — the ground truth of all of the above (metres, left-camera frame).

Rendered by ``tests/stereo_render.py``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def _jpg(path: Path, img: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 92])
    assert ok
    path.write_bytes(buf.tobytes())


def make(out: Path) -> None:
    sys.path.insert(0, str(REPO))
    import cv2

    from surgcli.calibration import write_opencv
    from tests import stereo_render as sr

    root = out / "stereo"
    root.mkdir(parents=True, exist_ok=True)
    rig = sr.default_rig(size=(640, 480), f=1100.0)
    write_opencv(rig.calibration(), root / "calib.yaml")
    truth: dict = {"units": "m", "frame": "left camera (x right, y down, z forward)",
                   "rig": {"size": list(rig.size), "baseline_m": 0.06, "toe_in_deg": 3.0}}

    def as_list(d: dict) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}

    needle = sr.Needle(center=np.array([0.004, -0.004, 0.22]), normal=sr.tilt_normal(25, -15), start_deg=20,
                       spin_deg=10, wire=0.0012)
    a, b = sr.render(rig, [needle], seed=1, noise=1.0)
    _jpg(root / "needle" / "left.jpg", a)
    _jpg(root / "needle" / "right.jpg", b)
    truth["needle"] = as_list(needle.truth())

    ring = sr.Ring(center=np.array([0.003, 0.004, 0.24]), normal=sr.tilt_normal(30, -10), line=0.002)
    a, b = sr.render(rig, [ring], seed=2, noise=1.0)
    _jpg(root / "ring" / "left.jpg", a)
    _jpg(root / "ring" / "right.jpg", b)
    truth["ring"] = as_list(ring.truth())

    tg = sr.Targets(plane_center=np.array([0.0, 0.005, 0.25]), normal=sr.tilt_normal(30, 0), disk_radius=0.003)
    a, b = sr.render(rig, [tg], seed=3, noise=1.0)
    _jpg(root / "targets" / "left.jpg", a)
    _jpg(root / "targets" / "right.jpg", b)
    truth["targets"] = as_list(tg.truth())

    seq = []
    for k in range(4):
        nd = sr.Needle(center=np.array([-0.006 + 0.004 * k, -0.002, 0.22 + 0.01 * k]),
                       normal=sr.tilt_normal(20 + 5 * k, -10), start_deg=20 + 10 * k, wire=0.0012)
        a, b = sr.render(rig, [nd], seed=10 + k, noise=1.0)
        _jpg(root / "seq" / "left" / f"{k:03d}.jpg", a)
        _jpg(root / "seq" / "right" / f"{k:03d}.jpg", b)
        seq.append(as_list(nd.truth()))
    truth["seq"] = seq

    for k, board in enumerate(sr.board_scenes()):
        a, b = sr.render(rig, [board], seed=30 + k, noise=1.0)
        _jpg(root / "boards" / f"left{k + 1:02d}.jpg", a)
        _jpg(root / "boards" / f"right{k + 1:02d}.jpg", b)
    truth["boards"] = {"inner_corners": [9, 6], "square_m": 0.015, "pairs": len(sr.board_scenes())}
    truth["calibration"] = {"K1": rig.K1.tolist(), "D1": rig.D1.tolist(), "K2": rig.K2.tolist(),
                            "D2": rig.D2.tolist(), "R": rig.R.tolist(), "T": rig.T.tolist()}

    # PnP: tool-tip points in a robot base frame and their (noisy) left pixels
    rng = np.random.default_rng(7)
    R = sr.rot("x", 150) @ sr.rot("z", 20)
    t = np.array([0.01, -0.02, 0.30])
    base_pts = rng.uniform([-0.04, -0.03, -0.02], [0.04, 0.03, 0.02], size=(12, 3))
    cam_pts = base_pts @ R.T + t
    px = rig.project(cam_pts, "left") + rng.normal(0, 0.3, (12, 2))
    with open(root / "pnp_points.csv", "w") as fh:
        fh.write("x,y,z,u,v\n")
        for p, q in zip(base_pts, px, strict=True):
            fh.write(f"{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{q[0]:.3f},{q[1]:.3f}\n")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    truth["camera_from_base"] = T.tolist()
    truth["pnp_pixel_noise_px"] = 0.3
    (root / "truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    del cv2


if __name__ == "__main__":
    make(Path(sys.argv[1] if len(sys.argv) > 1 else "sample_data"))
