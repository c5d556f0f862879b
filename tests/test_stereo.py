"""Stereo geometry and the three targets, on rendered pairs with known poses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surgcli.errors import DataError
from surgcli.parallel import Execution
from surgcli.stereo import (
    Rectifier,
    TriangulateOptions,
    circle_pose,
    find_targets,
    fit_circle_2d,
    fit_circle_3d,
    fit_plane,
    needle_pose,
    result_rows,
    stereo_frames,
    triangulate_frames,
)
from surgcli.vision import PRESETS
from tests import stereo_render as sr


@pytest.fixture(scope="module")
def rig() -> sr.Rig:
    return sr.default_rig()


@pytest.fixture(scope="module")
def rect(rig: sr.Rig) -> Rectifier:
    return Rectifier(rig.calibration())


# --- geometry -------------------------------------------------------------------------

def test_rectify_triangulate_recovers_points_exactly(rig: sr.Rig, rect: Rectifier) -> None:
    """Noise-free projections through distortion and a toed-in right camera come back to 1 µm."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-0.05, 0.05, 200), rng.uniform(-0.04, 0.04, 200), rng.uniform(0.2, 0.3, 200)])
    pl = rect.rectify(rig.project(X, "left"), "left")
    pr = rect.rectify(rig.project(X, "right"), "right")
    np.testing.assert_allclose(pl[:, 1], pr[:, 1], atol=1e-6)  # epipolar lines are rows
    np.testing.assert_allclose(rect.triangulate(pl, pr), X, atol=1e-6)
    np.testing.assert_allclose(rect.project_left(X), rig.project(X, "left"), atol=1e-9)


def test_fit_plane_svd() -> None:
    rng = np.random.default_rng(1)
    n = np.array([1.0, 2.0, -2.0]) / 3
    e1 = np.cross(n, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    P = np.array([0.1, 0.2, 0.3]) + rng.normal(size=(50, 1)) * e1 + rng.normal(size=(50, 1)) * e2
    c, normal, basis = fit_plane(P)
    assert abs(abs(normal @ n) - 1) < 1e-12
    np.testing.assert_allclose(basis @ normal, 0, atol=1e-12)
    with pytest.raises(DataError, match=r"expected shape \(n >= 3, 3\)"):
        fit_plane(np.zeros((2, 3)))


@settings(max_examples=40, deadline=None)
@given(cx=st.floats(-1, 1), cy=st.floats(-1, 1), r=st.floats(0.01, 2), start=st.floats(0, 6.28),
       span=st.floats(0.5, 6.28))
def test_geometric_circle_fit_is_exact(cx: float, cy: float, r: float, start: float, span: float) -> None:
    t = start + np.linspace(0, span, 30)
    c, rr = fit_circle_2d(np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)]))
    np.testing.assert_allclose(c, [cx, cy], atol=1e-7 * max(r, 1))
    assert rr == pytest.approx(r, rel=1e-7)


def test_geometric_fit_beats_kasa_on_a_noisy_arc() -> None:
    """On a 90° arc with noise the algebraic (Kasa) radius is biased low; the geometric one is not."""
    rng = np.random.default_rng(2)
    kasa_err, geo_err = [], []
    for _ in range(200):
        t = np.linspace(0, np.pi / 2, 60)
        p = np.column_stack([np.cos(t), np.sin(t)]) * 10.0 + rng.normal(0, 0.2, (60, 2))
        q = p - p.mean(axis=0)
        sol, *_ = np.linalg.lstsq(np.column_stack([2 * q, np.ones(60)]), (q**2).sum(axis=1), rcond=None)
        kasa_err.append(np.sqrt(sol[2] + sol[:2] @ sol[:2]) - 10.0)
        geo_err.append(fit_circle_2d(p)[1] - 10.0)
    assert np.mean(kasa_err) < -0.1
    assert abs(np.mean(geo_err)) < abs(np.mean(kasa_err)) / 3


def test_fit_circle_3d_exact() -> None:
    ring = sr.Ring(center=np.array([0.01, -0.02, 0.25]), normal=sr.tilt_normal(35, 20), radius=0.02)
    e1, e2 = sr.frame_from_normal(ring.normal)
    t = np.linspace(0.3, 2.5, 50)
    P = ring.center + ring.radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
    circ = fit_circle_3d(P)
    np.testing.assert_allclose(circ.center, ring.center, atol=1e-10)
    assert circ.radius == pytest.approx(0.02, abs=1e-10)
    assert circ.rms < 1e-10


# --- acceptance: rendered pairs ---------------------------------------------------------------

@pytest.mark.parametrize("k", range(len(sr.needle_scenes())))
def test_needle_pose_accuracy(rig: sr.Rig, rect: Rectifier, k: int) -> None:
    needle = sr.needle_scenes()[k]
    left, right = sr.render(rig, [needle], seed=k)
    pose = needle_pose(left, right, rect, *PRESETS["green-needle"])
    truth = needle.truth()
    assert np.linalg.norm(pose.center - truth["center"]) <= 0.001
    assert sr.angle_deg(pose.normal, truth["normal"]) <= 3.0
    assert sr.angle_deg(pose.rotation[:, 1], truth["y"]) <= 5.0
    assert abs(pose.radius - truth["radius"]) <= 0.0005
    R = pose.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(np.cross(R[:, 1], R[:, 2]), R[:, 0], atol=1e-12)  # x = y × z
    assert np.linalg.norm(pose.end_points - truth["end_points"], axis=1).max() < 0.0015
    assert pose.n_points >= 30 and pose.rms_residual_m < 0.001
    q = pose.quaternion
    assert np.linalg.norm(q) == pytest.approx(1.0)


@pytest.mark.parametrize("k", range(len(sr.ring_scenes())))
def test_ring_accuracy(rig: sr.Rig, rect: Rectifier, k: int) -> None:
    ring = sr.ring_scenes()[k]
    left, right = sr.render(rig, [ring], seed=10 + k)
    pose = circle_pose(left, right, rect, *PRESETS["dark-line"])
    truth = ring.truth()
    assert np.linalg.norm(pose.center - truth["center"]) <= 0.001
    assert sr.angle_deg(pose.normal, truth["normal"]) <= 2.0
    assert abs(pose.radius - truth["radius"]) <= 0.0005
    np.testing.assert_allclose(pose.rotation[:, 2], pose.normal)


@pytest.mark.parametrize("k", range(len(sr.target_scenes())))
def test_targets_accuracy(rig: sr.Rig, rect: Rectifier, k: int) -> None:
    scene = sr.target_scenes()[k]
    left, right = sr.render(rig, [scene], seed=20 + k)
    found = find_targets(left, right, rect, *PRESETS["red-markers"], region=PRESETS["tissue"])
    truth = scene.truth()["centers"]
    assert len(found.targets) == len(truth)
    assert found.unmatched_left == 0 and found.unmatched_right == 0
    got = np.array([t.center for t in found.targets])
    # matched left-most first: the order is the left image's x order
    xs = [t.left_px[0] for t in found.targets]
    assert xs == sorted(xs)
    for c in truth:
        assert np.min(np.linalg.norm(got - c, axis=1)) <= 0.001


def test_targets_outside_the_region_are_ignored(rig: sr.Rig, rect: Rectifier) -> None:
    scene = sr.target_scenes()[0]
    stray = sr.Targets(plane_center=np.array([0.0, -0.03, 0.25]), normal=sr.tilt_normal(30, 0),
                       offsets=[(0.0, 0.0)], patch=(0.0, 0.0))
    left, right = sr.render(rig, [scene, stray], seed=5)
    inside = find_targets(left, right, rect, *PRESETS["red-markers"], region=PRESETS["tissue"])
    everywhere = find_targets(left, right, rect, *PRESETS["red-markers"])
    assert len(inside.targets) == 4
    assert len(everywhere.targets) == 5



def test_overlay_draws_the_fitted_circle_and_the_axes_where_they_are(rig: sr.Rig, rect: Rectifier) -> None:
    """The overlay's cyan circle lies on the true needle circle and each axis arrow along its true axis."""
    from surgcli.stereo import draw_overlay

    needle = sr.needle_scenes()[0]
    left, right = sr.render(rig, [needle], seed=0)
    pose = needle_pose(left, right, rect, *PRESETS["green-needle"])
    img = draw_overlay(left, pose, rect)
    assert img.shape == left.shape

    def drawn(bgr: tuple[int, int, int]) -> np.ndarray:
        m = np.all(img == bgr, axis=2) & ~np.all(left == bgr, axis=2)
        ys, xs = np.nonzero(m)
        return np.column_stack([xs, ys]).astype(float)

    truth = needle.truth()
    c, r = truth["center"], truth["radius"]
    e1, e2 = sr.frame_from_normal(truth["normal"])
    t = np.linspace(0, 2 * np.pi, 2000)
    ring = rect.project_left(c + r * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2))
    cyan = drawn((255, 255, 0))
    assert len(cyan) > 50
    dist = np.min(np.linalg.norm(cyan[:, None, :] - ring[None, :, :], axis=2), axis=1)
    assert np.percentile(dist, 90) < 3.0
    z = truth["normal"] * np.sign(truth["normal"] @ pose.normal)
    for bgr, axis in (((0, 0, 255), truth["x"]), ((0, 255, 0), truth["y"]), ((255, 0, 0), z)):
        px = drawn(bgr)
        assert len(px) > 30, bgr
        a, b = rect.project_left(np.stack([c, c + axis * r]))
        assert np.linalg.norm(px.mean(axis=0) - (a + b) / 2) < 8.0, bgr

# --- errors ---------------------------------------------------------------------------------------

def test_no_pixels_in_range(rig: sr.Rig, rect: Rectifier) -> None:
    left, right = sr.render(rig, [], seed=0)
    with pytest.raises(DataError) as exc:
        needle_pose(left, right, rect, (40, 80, 40), (85, 255, 255), names=("left.png", "right.png"))
    assert str(exc.value) == "no needle-coloured pixels in left.png (HSV 40,80,40–85,255,255)"


def test_wrong_image_size(rig: sr.Rig, rect: Rectifier) -> None:
    small = sr.default_rig(size=(640, 480))
    left, right = sr.render(small, [sr.needle_scenes()[0]], seed=0)
    with pytest.raises(DataError, match="left.png: image is 640×480 but the calibration .* is for 1280×960"):
        needle_pose(left, right, rect, names=("left.png", "right.png"))


# --- many frames ----------------------------------------------------------------------------------

def test_triangulate_frames_from_folders(tmp_path, rig: sr.Rig) -> None:
    import cv2

    small = sr.default_rig(size=(640, 480))
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    truths = []
    for k in range(3):
        nd = sr.Needle(center=np.array([0.002 * k, 0.0, 0.22 + 0.01 * k]), normal=sr.tilt_normal(25, -10),
                       wire=0.0012)
        a, b = sr.render(small, [nd], seed=k) if k != 1 else sr.render(small, [], seed=k)  # frame 1: no needle
        cv2.imwrite(str(tmp_path / "L" / f"f{k}.png"), a)
        cv2.imwrite(str(tmp_path / "R" / f"f{k}.png"), b)
        truths.append(nd.truth())
    opts = TriangulateOptions("needle", *PRESETS["green-needle"])
    df, failed = triangulate_frames(stereo_frames(tmp_path / "L", tmp_path / "R", demo="d", rate=10.0),
                                    small.calibration(), opts, Execution(jobs=2))
    assert failed == 1
    assert df["frame"].tolist() == [0, 1, 2]
    assert df["ok"].tolist() == [True, False, True]
    np.testing.assert_allclose(df["t"], [0.0, 0.1, 0.2])
    for k in (0, 2):
        row = df.iloc[k]
        assert np.linalg.norm(row[["x", "y", "z"]].to_numpy(float) - truths[k]["center"]) < 0.0015
    assert np.isnan(df.iloc[1]["x"])
    assert result_rows(None, "targets", 3, 0.3, "d")[0]["object"] == "target0"


def test_needle_among_distractors_and_broken_by_an_occluder(rig: sr.Rig, rect: Rectifier) -> None:
    """A green blob and a dark ring elsewhere are ignored; a needle cut in two by an instrument is
    still one needle (both pieces lie on its ellipse)."""
    needle = sr.needle_scenes()[0]
    blob = sr.Needle(center=needle.center + np.array([0.04, 0.02, 0.0]), normal=sr.tilt_normal(0, 0),
                     radius=0.002, span_deg=300, wire=0.002)
    ring = sr.Ring(center=needle.center + np.array([-0.03, -0.02, 0.02]), normal=sr.tilt_normal(20, 10))
    left, right = sr.render(rig, [ring, needle, blob], seed=7)
    pose = needle_pose(left, right, rect)
    truth = needle.truth()
    assert np.linalg.norm(pose.center - truth["center"]) <= 0.001
    assert sr.angle_deg(pose.normal, truth["normal"]) <= 3.0
    assert abs(pose.radius - truth["radius"]) <= 0.0005
    kw = {"center": needle.center, "normal": needle.normal, "radius": needle.radius, "spin_deg": needle.spin_deg}
    first = sr.Needle(start_deg=needle.start_deg, span_deg=80, **kw)
    second = sr.Needle(start_deg=needle.start_deg + 100, span_deg=80, **kw)
    left, right = sr.render(rig, [first, second], seed=8)
    pose = needle_pose(left, right, rect)
    assert np.linalg.norm(pose.center - truth["center"]) <= 0.001
    assert sr.angle_deg(pose.rotation[:, 1], truth["y"]) <= 5.0
    assert np.linalg.norm(pose.end_points - truth["end_points"], axis=1).max() < 0.0015


@settings(max_examples=25, deadline=None)
@given(baseline=st.floats(0.004, 0.15), toe=st.floats(-6.0, 6.0), ratio=st.floats(3.0, 60.0),
       seed=st.integers(0, 2**16))
def test_triangulation_is_exact_for_any_rig(baseline: float, toe: float, ratio: float, seed: int) -> None:
    """Endoscope-like (4 mm) to bench-rig (150 mm) baselines, toed in or out, objects 3–60 baselines
    away: noise-free points (in both views) come back."""
    z = baseline * ratio
    rig = sr.default_rig(size=(640, 480), baseline=baseline, toe_deg=toe)
    rect = Rectifier(rig.calibration())
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-0.2, 0.2, 20) * z, rng.uniform(-0.15, 0.15, 20) * z,
                         z * rng.uniform(0.9, 1.1, 20)])
    X[:, 0] += baseline / 2  # between the two cameras, in view of both
    got = rect.triangulate(rect.rectify(rig.project(X, "left"), "left"), rect.rectify(rig.project(X, "right"), "right"))
    np.testing.assert_allclose(got, X, atol=1e-9 + 1e-7 * z * ratio)


def test_oblique_and_edge_on_needles(rig: sr.Rig, rect: Rectifier) -> None:
    """65° from face-on is still within the required accuracy; nearly edge-on is flagged, not trusted."""
    needle = sr.Needle(center=np.array([0.0, 0.0, 0.25]), normal=sr.tilt_normal(0, 65))
    left, right = sr.render(rig, [needle], seed=1)
    pose = needle_pose(left, right, rect)
    truth = needle.truth()
    assert np.linalg.norm(pose.center - truth["center"]) <= 0.001
    assert sr.angle_deg(pose.normal, truth["normal"]) <= 3.0
    assert sr.angle_deg(pose.rotation[:, 1], truth["y"]) <= 5.0
    assert pose.view_angle_deg == pytest.approx(65, abs=1.5)
    assert result_rows(pose, "needle", 0, 0.0, "d")[0]["ok"]
    edge = sr.Needle(center=np.array([0.0, 0.0, 0.25]), normal=sr.tilt_normal(0, 80))
    left, right = sr.render(rig, [edge], seed=1)
    import logging

    messages: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda record: messages.append(record.getMessage())  # type: ignore[method-assign]
    logger = logging.getLogger("surgcli")
    logger.addHandler(handler)
    try:
        pose = needle_pose(left, right, rect)
    finally:
        logger.removeHandler(handler)
    assert any("nearly edge-on" in m for m in messages)
    assert not result_rows(pose, "needle", 0, 0.0, "d")[0]["ok"]


@pytest.mark.parametrize("source", ["images", "video"])
def test_folders_and_videos_give_the_pairs_of_the_formats_frames_table(tmp_path, source) -> None:
    """stereo_frames (two folders or videos, read directly) and the frames table formats' stereo readers
    make (read through frames_table_pairs) give the same pairs, numbered and timed alike."""
    import cv2

    from surgcli.cli import app
    from surgcli.stereo import frames_table_pairs
    from surgcli.tables import read_table
    from tests.helpers import SurgRunner

    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
              for _ in range(12)]
    if source == "images":
        for side, k in (("L", 0), ("R", 1)):
            (tmp_path / side).mkdir()
            for i, pair in enumerate(frames):  # natural order: f2 before f10
                cv2.imwrite(str(tmp_path / side / f"f{i}.png"), pair[k])
        left, right = tmp_path / "L", tmp_path / "R"
    else:
        left, right = tmp_path / "l.avi", tmp_path / "r.avi"
        for path, k in ((left, 0), (right, 1)):
            out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (32, 24))
            for pair in frames:
                out.write(pair[k])
            out.release()
    fmt = {"images": "stereo-images", "video": "stereo-video"}[source]
    r = SurgRunner().invoke(app, ["ingest", str(left), str(right), "--format", fmt, "--rate", "15", "--demo", "d",
                                 "-o", str(tmp_path / "frames.parquet")])
    assert r.exit_code == 0, r.stderr
    direct = list(stereo_frames(left, right, demo="d", rate=15.0))
    via_table = list(frames_table_pairs(read_table(tmp_path / "frames.parquet", kind="frames")))
    assert len(direct) == len(via_table) == 12
    for a, b in zip(direct, via_table, strict=True):
        assert (a.frame, a.t, a.demo) == (b.frame, b.t, b.demo)
        for x, y in zip(a.load(), b.load(), strict=True):
            np.testing.assert_array_equal(x, y)
    assert [f.frame for f in direct] == list(range(12))
