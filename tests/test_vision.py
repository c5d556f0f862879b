"""HSV segmentation (with red wrap-around), RANSAC ellipses, blobs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surgcli.errors import UsageError
from surgcli.vision import (
    PRESETS,
    Ellipse,
    blob_centroids,
    blobs,
    fit_conic,
    format_hsv,
    half_width,
    hsv_mask,
    mask_pixels,
    parse_hsv,
    ransac_ellipse,
    region_mask,
    resolve_range,
    sampson_distance,
)


def _hsv_image(hues: list[int], s: int = 200, v: int = 200) -> np.ndarray:
    hsv = np.array([[[h, s, v] for h in hues]], dtype=np.uint8)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def test_red_range_wraps_around_zero() -> None:
    img = _hsv_image([0, 5, 10, 15, 90, 165, 172, 179])
    m = hsv_mask(img, (170, 100, 80), (10, 255, 255))
    # hue survives the round trip to BGR to within a unit
    got = [bool(v) for v in m[0]]
    assert got == [True, True, True, False, False, False, True, True]
    plain = hsv_mask(img, (10, 100, 80), (170, 255, 255))
    assert [bool(v) for v in plain[0]] == [False, False, True, True, True, True, False, False]


def test_green_needle_preset_and_dark_line() -> None:
    img = _hsv_image([30, 40, 62, 85, 100])
    m = hsv_mask(img, *PRESETS["green-needle"])
    assert [bool(v) for v in m[0]] == [False, True, True, True, False]
    dark = np.array([[[10, 10, 10], [50, 50, 50], [200, 200, 200]]], dtype=np.uint8)
    assert [bool(v) for v in hsv_mask(dark, *PRESETS["dark-line"])[0]] == [True, True, False]


def test_parse_and_resolve_ranges() -> None:
    assert parse_hsv("40,80,40") == (40, 80, 40)
    assert format_hsv((40, 80, 40), (85, 255, 255)) == "40,80,40–85,255,255"
    with pytest.raises(UsageError, match="out of range"):
        parse_hsv("180,0,0")
    with pytest.raises(UsageError, match="expected 3 numbers"):
        parse_hsv("1,2")
    with pytest.raises(UsageError, match="integers"):
        parse_hsv("a,b,c")
    assert resolve_range(None, None, None, "needle") == PRESETS["green-needle"]
    assert resolve_range(None, None, None, "targets") == PRESETS["red-markers"]
    assert resolve_range(None, "1,2,3", "4,5,6", "needle") == ((1, 2, 3), (4, 5, 6))
    with pytest.raises(UsageError, match="go together"):
        resolve_range(None, "1,2,3", None, "needle")
    with pytest.raises(UsageError, match="unknown preset"):
        resolve_range("blue", None, None, "needle")


def _ellipse_points(cx: float, cy: float, a: float, b: float, ang: float, t: np.ndarray) -> np.ndarray:
    ca, sa = np.cos(ang), np.sin(ang)
    x, y = a * np.cos(t), b * np.sin(t)
    return np.stack([cx + ca * x - sa * y, cy + sa * x + ca * y], axis=1)


@settings(max_examples=40, deadline=None)
@given(cx=st.floats(-500, 1500), cy=st.floats(-500, 1500), a=st.floats(5, 400), ratio=st.floats(0.2, 1.0),
       ang=st.floats(0, np.pi))
def test_fit_conic_recovers_exact_ellipse(cx: float, cy: float, a: float, ratio: float, ang: float) -> None:
    pts = _ellipse_points(cx, cy, a, a * ratio, ang, np.linspace(0, 2 * np.pi, 40, endpoint=False))
    coef = fit_conic(pts)
    assert np.max(sampson_distance(coef, pts)) < 1e-6 * a
    e = Ellipse(coef, np.ones(len(pts), bool), 1.0)
    centre, axes, _ = e.geometry()
    np.testing.assert_allclose(centre, [cx, cy], atol=1e-5 * a)
    np.testing.assert_allclose(sorted(axes), sorted([a, a * ratio]), rtol=1e-6)
    # F < 0 inside
    assert e.value(np.array([[cx, cy]]))[0] < 0


def test_ransac_ellipse_ignores_outliers_on_a_thick_arc() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(0.2, 0.2 + np.pi, 1500)   # half an ellipse
    pts = _ellipse_points(400, 300, 80, 50, 0.4, t)
    # a stroke 5 px wide: spread along the normal
    normal = pts - np.array([400, 300])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    pts = pts + normal * rng.uniform(-2.5, 2.5, (len(pts), 1))
    outliers = rng.uniform([0, 0], [800, 600], (400, 2))
    allp = np.vstack([pts, outliers])
    ell = ransac_ellipse(allp, threshold=4.0, seed=1)
    assert ell is not None
    centre, axes, _ = ell.geometry()
    np.testing.assert_allclose(centre, [400, 300], atol=3.0)
    np.testing.assert_allclose(sorted(axes), [50, 80], atol=3.0)
    assert ell.inliers[:1500].mean() > 0.97
    assert ell.inliers[1500:].mean() < 0.1
    assert ransac_ellipse(allp[:4], threshold=4.0) is None


def test_blobs_centroids_and_region() -> None:
    m = np.zeros((200, 300), np.uint8)
    cv2.circle(m, (50, 60), 10, 255, -1)
    cv2.circle(m, (200, 120), 6, 255, -1)
    cv2.rectangle(m, (280, 10), (281, 11), 255, -1)  # 4 px: dropped by min_area
    for found in (blobs(m, min_area=10), blob_centroids(m, min_area=10)):
        assert len(found) == 2
        assert found[0].x == pytest.approx(50, abs=0.05) and found[0].y == pytest.approx(60, abs=0.05)
        assert found[1].x == pytest.approx(200, abs=0.05) and found[1].y == pytest.approx(120, abs=0.05)
    assert mask_pixels(m).shape == (int((m > 0).sum()), 2)
    img = np.full((200, 300, 3), 255, np.uint8)
    tan = cv2.cvtColor(np.uint8([[[24, 110, 200]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
    cv2.rectangle(img, (20, 20), (150, 150), tan, -1)
    cv2.circle(img, (80, 80), 10, (0, 0, 220), -1)  # a hole of another colour inside
    reg = region_mask(img, *PRESETS["tissue"])
    assert reg[80, 80] == 255 and reg[10, 10] == 0 and reg[150, 150] == 255


def test_half_width_of_a_line() -> None:
    m = np.zeros((100, 200), np.uint8)
    cv2.line(m, (20, 50), (180, 50), 255, 7)
    width = int((m[:, 100] > 0).sum())  # OpenCV draws this 9 px wide
    assert half_width(m) == pytest.approx(width / 2, abs=0.6)
    assert half_width(np.zeros((5, 5), np.uint8)) == 0.0
