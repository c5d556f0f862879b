"""A small synthetic stereo renderer with known ground truth (for tests and sample data).

It renders, into a pair of distorted images from a slightly toed-in stereo rig,

* a green circular needle (an open arc drawn as a tube of constant width),
* a dark pattern ring painted on a plane (an annulus, so its width is foreshortened),
* red disk targets on a tan tissue patch.

Everything is drawn by projecting densely sampled 3-D geometry through
``cv2.projectPoints`` (with the lens distortion) and filling anti-aliased masks;
nothing here shares code with :mod:`surgcli.stereo`. Lengths in metres; the
left-camera frame is OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np


@dataclass
class Rig:
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    size: tuple[int, int]

    def calibration(self) -> Any:
        from surgcli.calibration import StereoCalibration

        return StereoCalibration(K1=self.K1, D1=self.D1, K2=self.K2, D2=self.D2, R=self.R, T=self.T,
                                 image_size=self.size, source="stereo_render")

    def project(self, X: np.ndarray, side: str) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=np.float64)
        if side == "left":
            p, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), self.K1, self.D1)
        else:
            p, _ = cv2.projectPoints(X, cv2.Rodrigues(self.R)[0], self.T, self.K2, self.D2)
        return p.reshape(-1, 2)

    def depth(self, X: np.ndarray, side: str) -> np.ndarray:
        return X[:, 2] if side == "left" else (X @ self.R.T + self.T)[:, 2]


def rot(axis: str, deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def default_rig(size: tuple[int, int] = (1280, 960), baseline: float = 0.06, toe_deg: float = 3.0,
                f: float = 1100.0) -> Rig:
    """Two cameras with distortion; the right one ``baseline`` m to the right, turned
    ``toe_deg`` towards the left one (plus a small roll and pitch)."""
    w, h = size
    s = w / 1280.0
    K1 = np.array([[f * s, 0, w / 2 + 6.5 * s], [0, f * s * 1.001, h / 2 - 4.2 * s], [0, 0, 1]])
    K2 = np.array([[f * s * 0.997, 0, w / 2 - 5.1 * s], [0, f * s * 0.998, h / 2 + 3.3 * s], [0, 0, 1]])
    D1 = np.array([-0.12, 0.09, 0.0006, -0.0004, -0.02])
    D2 = np.array([-0.10, 0.06, -0.0003, 0.0005, -0.01])
    # orientation of the right camera in the left frame: toed in (turned towards -x), small roll/pitch
    R_left_right = rot("y", -toe_deg) @ rot("x", 0.4) @ rot("z", 0.3)
    C = np.array([baseline, 0.001, 0.0005])
    R = R_left_right.T
    T = -R @ C
    return Rig(K1, D1, K2, D2, R, T, size)


def _hsv_bgr(h: int, s: int, v: int) -> np.ndarray:
    px = np.array([[[h, s, v]]], dtype=np.uint8)
    return cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0].astype(np.float64)


GREEN = _hsv_bgr(62, 200, 170)
RED = _hsv_bgr(2, 220, 200)
DARK = _hsv_bgr(110, 40, 25)
TAN = _hsv_bgr(24, 110, 200)
FABRIC = _hsv_bgr(100, 12, 210)


def frame_from_normal(normal: np.ndarray, spin_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Two unit in-plane directions for a plane with ``normal`` (rotated by ``spin_deg``)."""
    n = normal / np.linalg.norm(normal)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = a - (a @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    t = np.radians(spin_deg)
    return np.cos(t) * e1 + np.sin(t) * e2, -np.sin(t) * e1 + np.cos(t) * e2


def tilt_normal(tilt_x_deg: float, tilt_y_deg: float) -> np.ndarray:
    """A plane normal facing the camera (−z) tilted about x then y."""
    return rot("y", tilt_y_deg) @ rot("x", tilt_x_deg) @ np.array([0, 0, -1.0])


@dataclass
class Needle:
    center: np.ndarray
    normal: np.ndarray
    radius: float = 0.012
    start_deg: float = 30.0
    span_deg: float = 180.0
    spin_deg: float = 0.0
    wire: float = 0.0009  # tube diameter, m

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return frame_from_normal(self.normal, self.spin_deg)

    def points(self, n: int = 800) -> np.ndarray:
        e1, e2 = self.basis()
        a = np.radians(self.start_deg + np.linspace(0, self.span_deg, n))
        return self.center + self.radius * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)

    def truth(self) -> dict[str, Any]:
        """Ground truth in the convention of the needle frame: z towards the camera,
        y from end 0 to end 1, x = y × z pointing at the arc's middle."""
        p = self.points(3)
        e0, mid, e1 = p[0], p[1], p[2]
        z = self.normal / np.linalg.norm(self.normal)
        if z @ self.center > 0:
            z = -z
        y = e1 - e0
        y -= (y @ z) * z
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        if x @ (mid - self.center) < 0:
            e0, e1, y, x = e1, e0, -y, -x
        return {"center": self.center, "radius": self.radius, "normal": z, "x": x, "y": y,
                "end_points": np.stack([e0, e1])}


@dataclass
class Ring:
    center: np.ndarray
    normal: np.ndarray
    radius: float = 0.025
    line: float = 0.0015  # line width on the plane, m

    def truth(self) -> dict[str, Any]:
        z = self.normal / np.linalg.norm(self.normal)
        if z @ self.center > 0:
            z = -z
        return {"center": self.center, "radius": self.radius, "normal": z}


@dataclass
class Targets:
    """Red disks lying on a tan tissue patch (a plane)."""

    plane_center: np.ndarray
    normal: np.ndarray
    offsets: list[tuple[float, float]] = field(default_factory=lambda: [(-0.02, -0.008), (0.0, 0.01),
                                                                         (0.018, -0.004), (0.03, 0.012)])
    disk_radius: float = 0.0025
    patch: tuple[float, float] = (0.09, 0.06)

    def centers(self) -> np.ndarray:
        e1, e2 = frame_from_normal(self.normal)
        return np.array([self.plane_center + a * e1 + b * e2 for a, b in self.offsets])

    def truth(self) -> dict[str, Any]:
        return {"centers": self.centers()}


@dataclass
class Board:
    """A chessboard with ``cols × rows`` inner corners and ``square`` m squares, on a white margin."""

    center: np.ndarray
    normal: np.ndarray
    spin_deg: float = 0.0
    cols: int = 9
    rows: int = 6
    square: float = 0.02

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return frame_from_normal(self.normal, self.spin_deg)

    def corners(self) -> np.ndarray:
        """Inner corners, row by row (OpenCV's order for an unrotated board), shape (cols*rows, 3)."""
        e1, e2 = self.basis()
        i, j = np.meshgrid(np.arange(self.cols) - (self.cols - 1) / 2, np.arange(self.rows) - (self.rows - 1) / 2)
        return self.center + self.square * (i.reshape(-1, 1) * e1 + j.reshape(-1, 1) * e2)


def _background(size: tuple[int, int], colour: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    w, h = size
    low = rng.normal(0, 6, (h // 16 + 1, w // 16 + 1, 3)).astype(np.float32)
    tex = cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(colour[None, None, :] + tex, 0, 255).astype(np.float64)


def _blend(img: np.ndarray, mask: np.ndarray, colour: np.ndarray) -> None:
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0 or h == 0:
        return
    a = (mask[y:y + h, x:x + w].astype(np.float64) / 255.0)[..., None]
    roi = img[y:y + h, x:x + w]
    roi *= 1 - a
    roi += a * colour[None, None, :]


SS = 4  # supersampling factor of the masks


def _roi(size: tuple[int, int], pts: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    w, h = size
    x0 = int(np.clip(np.floor(pts[:, 0].min()) - margin, 0, w))
    y0 = int(np.clip(np.floor(pts[:, 1].min()) - margin, 0, h))
    x1 = int(np.clip(np.ceil(pts[:, 0].max()) + margin + 1, 0, w))
    y1 = int(np.clip(np.ceil(pts[:, 1].max()) + margin + 1, 0, h))
    return x0, y0, x1, y1


def _hi(p: np.ndarray, x0: int = 0, y0: int = 0) -> np.ndarray:
    """Pixel coordinates → fixed-point (shift 4) coordinates of the supersampled canvas of a
    region whose top-left pixel is (x0, y0)."""
    q = p - np.array([x0, y0], dtype=np.float64)
    return np.round(((q + 0.5) * SS - 0.5) * 16).astype(np.int32)


def _coverage(size: tuple[int, int], pts: np.ndarray, margin: int, draw) -> np.ndarray:
    """Exact pixel coverage (0–255) of a shape drawn on a supersampled canvas of its bounding box."""
    w, h = size
    out = np.zeros((h, w), np.uint8)
    x0, y0, x1, y1 = _roi(size, pts, margin)
    if x1 <= x0 or y1 <= y0:
        return out
    hi = np.zeros(((y1 - y0) * SS, (x1 - x0) * SS), np.uint8)
    draw(hi, x0, y0)
    out[y0:y1, x0:x1] = cv2.resize(hi, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    return out


def _poly_mask(size: tuple[int, int], polys: list[np.ndarray]) -> np.ndarray:
    pts = np.vstack(polys)
    return _coverage(size, pts, 2, lambda hi, x0, y0: cv2.fillPoly(
        hi, [_hi(p, x0, y0) for p in polys], 255, cv2.LINE_8, shift=4))


def _disk_polygon(center: np.ndarray, normal: np.ndarray, r: float, n: int = 720) -> np.ndarray:
    e1, e2 = frame_from_normal(normal)
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(center + r * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2))


def render(rig: Rig, objects: list[Any], seed: int = 0, noise: float = 2.0,
           background: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render ``objects`` (Needle, Ring, Targets) into a (left, right) pair of BGR uint8 images."""
    rng = np.random.default_rng(seed)
    out = []
    for side in ("left", "right"):
        img = _background(rig.size, FABRIC if background is None else background, rng)
        for ob in objects:
            if isinstance(ob, Targets):
                e1, e2 = frame_from_normal(ob.normal)
                pw, ph = ob.patch
                quad = np.array([ob.plane_center + sx * pw / 2 * e1 + sy * ph / 2 * e2
                                 for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
                # subdivide the edges so distortion bends them
                edges = np.concatenate([np.linspace(quad[i], quad[(i + 1) % 4], 60, endpoint=False)
                                        for i in range(4)])
                _blend(img, _poly_mask(rig.size, [rig.project(edges, side)]), TAN)
                for c in ob.centers():
                    poly = rig.project(_disk_polygon(c, ob.normal, ob.disk_radius), side)
                    _blend(img, _poly_mask(rig.size, [poly]), RED)
            elif isinstance(ob, Board):
                e1, e2 = ob.basis()
                sq = ob.square

                def square_at(a: float, b: float, wa: float, wb: float, ob: Board = ob, e1=e1, e2=e2) -> np.ndarray:
                    c = [ob.center + (a + da) * e1 + (b + db) * e2 for da, db in ((0, 0), (wa, 0), (wa, wb), (0, wb))]
                    return np.concatenate([np.linspace(c[k], c[(k + 1) % 4], 12, endpoint=False) for k in range(4)])

                hw_, hh_ = (ob.cols + 1) / 2 * sq, (ob.rows + 1) / 2 * sq
                pad = 1.5 * sq
                _blend(img, _poly_mask(rig.size, [rig.project(square_at(-hw_ - pad, -hh_ - pad, 2 * (hw_ + pad),
                                                                   2 * (hh_ + pad)), side)]),
                       np.array([235.0, 235.0, 235.0]))
                blacks = [rig.project(square_at(-hw_ + i * sq, -hh_ + j * sq, sq, sq), side)
                          for i in range(ob.cols + 1) for j in range(ob.rows + 1) if (i + j) % 2 == 0]
                _blend(img, _poly_mask(rig.size, blacks), np.array([20.0, 20.0, 20.0]))
            elif isinstance(ob, Ring):
                outer = rig.project(_disk_polygon(ob.center, ob.normal, ob.radius + ob.line / 2), side)
                inner = rig.project(_disk_polygon(ob.center, ob.normal, ob.radius - ob.line / 2), side)
                m = _poly_mask(rig.size, [outer]).astype(np.int16) - _poly_mask(rig.size, [inner]).astype(np.int16)
                _blend(img, np.clip(m, 0, 255).astype(np.uint8), DARK)
            elif isinstance(ob, Needle):
                X = ob.points()
                px = rig.project(X, side)
                z = float(np.mean(rig.depth(X, side)))
                f = rig.K1[0, 0] if side == "left" else rig.K2[0, 0]
                thick = max(2, int(round(SS * f * ob.wire / z)))
                m = _coverage(rig.size, px, thick // SS + 3, lambda hi, x0, y0, px=px, thick=thick: cv2.polylines(
                    hi, [_hi(px, x0, y0)], False, 255, thick, cv2.LINE_8, shift=4))
                _blend(img, m, GREEN)
            else:  # pragma: no cover
                raise TypeError(type(ob))
        img += rng.normal(0, noise, img.shape)
        out.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
    return out[0], out[1]


def needle_scenes() -> list[Needle]:
    """Needle poses at 0.2–0.3 m, tilted 15–50° from facing the camera."""
    return [
        Needle(center=np.array([0.004, -0.006, 0.22]), normal=tilt_normal(25, -15), start_deg=20, spin_deg=10),
        Needle(center=np.array([-0.015, 0.010, 0.25]), normal=tilt_normal(-35, 20), start_deg=200, spin_deg=-30),
        Needle(center=np.array([0.020, 0.004, 0.28]), normal=tilt_normal(15, 40), start_deg=100, radius=0.010),
        Needle(center=np.array([0.000, 0.015, 0.30]), normal=tilt_normal(45, 5), start_deg=-60, radius=0.013),
    ]


def ring_scenes() -> list[Ring]:
    return [
        Ring(center=np.array([0.003, 0.004, 0.24]), normal=tilt_normal(30, -10)),
        Ring(center=np.array([-0.020, -0.010, 0.28]), normal=tilt_normal(-20, 25), radius=0.02),
        Ring(center=np.array([0.015, 0.012, 0.21]), normal=tilt_normal(40, 15), radius=0.022),
    ]


def target_scenes() -> list[Targets]:
    return [
        Targets(plane_center=np.array([0.0, 0.005, 0.25]), normal=tilt_normal(30, 0)),
        Targets(plane_center=np.array([-0.01, -0.01, 0.22]), normal=tilt_normal(-15, 20),
                offsets=[(-0.03, 0.0), (-0.01, 0.012), (0.012, -0.01)]),
    ]


def board_scenes() -> list[Board]:
    """Chessboard poses for a stereo calibration at 0.25–0.35 m."""
    out = []
    for k, (tx, ty, ax, ay, spin, z) in enumerate([(0, 0, 0, 0, 0, 0.30), (-0.03, 0.01, 20, -15, 5, 0.28),
                                                   (0.03, -0.01, -20, 15, -8, 0.32), (0.0, 0.02, 30, 20, 10, 0.35),
                                                   (0.02, 0.0, -25, -25, -5, 0.27), (-0.02, -0.02, 10, 30, 15, 0.33)]):
        del k
        out.append(Board(center=np.array([tx, ty, z]), normal=tilt_normal(ax, ay), spin_deg=spin, square=0.015))
    return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors, degrees."""
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))
