"""``surg score-cut`` through the CLI: JSON, tables, overlay, bad inputs, sample_data."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from surgcli.cli import app


def ring_csv(path: Path, r_mm: float, off_mm: float = 0.0, n: int = 2048) -> Path:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.column_stack([off_mm + r_mm * np.cos(a), r_mm * np.sin(a)]) / 1000
    path.write_text("x,y\n" + "\n".join(f"{x:.9f},{y:.9f}" for x, y in xy) + "\n")
    return path


def test_json_fields(runner, tmp_path: Path):
    p = ring_csv(tmp_path / "cut.csv", 22.0)
    r = runner.invoke(app, ["score-cut", str(p), "--center", "0,0", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert {"q", "q_raw", "e_inner_mm2", "e_outer_mm2", "annulus_mm2", "pattern"} <= set(d)
    assert d["q"] == pytest.approx(77.5, abs=0.05)
    assert d["e_inner_mm2"] == pytest.approx(45 * math.pi, abs=0.3)
    assert d["annulus_mm2"] == pytest.approx(200 * math.pi)
    assert d["pattern"] == {"center": [0.0, 0.0], "diameter": 0.05, "tolerance": 0.002}


def test_negative_raw_score(runner, tmp_path: Path):
    r = runner.invoke(app, ["score-cut", str(ring_csv(tmp_path / "c.csv", 32.0)), "--center", "0,0", "--json"])
    d = json.loads(r.stdout)
    assert d["q"] == 0.0 and d["q_raw"] == pytest.approx(-47.5, abs=0.05)


def test_table_output(runner, tmp_path: Path):
    r = runner.invoke(app, ["score-cut", str(ring_csv(tmp_path / "c.csv", 25.0, 3.0)), "--center", "0,0"])
    assert r.exit_code == 0
    rows = dict(line.split("\t") for line in r.stdout.splitlines()[2:])
    assert float(rows["q"]) == pytest.approx(91.196, abs=0.05)


def test_overlay_written(runner, tmp_path: Path):
    out = tmp_path / "o.png"
    r = runner.invoke(app, ["score-cut", str(ring_csv(tmp_path / "c.csv", 25.0, 3.0)), "--center", "0,0",
                            "--overlay", str(out), "--json"])
    assert r.exit_code == 0, r.output
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 500 and img.shape[1] > 500
    assert np.count_nonzero(img.min(axis=2) < 250) > 10_000


def test_mask_cli(runner, tmp_path: Path):
    yy, xx = np.mgrid[0:700, 0:700]
    m = ((xx - 350) ** 2 + (yy - 350) ** 2 <= 280**2).astype(np.uint8) * 255  # r = 28 mm at 10 px/mm
    cv2.imwrite(str(tmp_path / "m.png"), m)
    r = runner.invoke(app, ["score-cut", str(tmp_path / "m.png"), "--scale", "1e-4", "--center", "0.035,0.035",
                            "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["q"] == pytest.approx(72.5, abs=0.5)


@pytest.mark.parametrize("args,code,msg", [
    (["--center", "0"], 2, "--center: expected 2 numbers"),
    (["--center", "a,b"], 2, "--center: expected comma-separated numbers"),
    (["--center", "0,0", "--scale", "1e-4"], 2, "--scale applies to images"),
    (["--center", "0,0", "--tolerance", "0.03"], 2, "--tolerance"),
    (["--center", "0,0", "--hsv-low", "0,0,0"], 2, "go together"),
])
def test_usage_errors(runner, tmp_path: Path, args, code, msg):
    out = tmp_path / "o.png"
    r = runner.invoke(app, ["score-cut", str(ring_csv(tmp_path / "c.csv", 25.0, n=64)), *args,
                            "--overlay", str(out)])
    assert r.exit_code == code
    assert msg in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("text,msg", [
    ("x,y\n0,0\n0.01,abc\n0,0.01\n", "c.csv:3: column y: expected a number in metres, found 'abc'"),
    ("u,v\n0,0\n", "expected a header with columns x,y"),
    ("x,y\n0,0\n1,1\n", "at least 3 distinct vertices"),
])
def test_bad_data(runner, tmp_path: Path, text, msg):
    p = tmp_path / "c.csv"
    p.write_text(text)
    out = tmp_path / "o.png"
    r = runner.invoke(app, ["score-cut", str(p), "--center", "0,0", "--overlay", str(out)])
    assert r.exit_code == 1
    assert msg in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.output
    assert not out.exists()



@pytest.mark.parametrize("kind,extra,msg", [
    ("grey", [], "expected a binary mask (black and white)"),
    ("black", [], "no white"),
    ("grey", ["--hsv-low", "100,200,200", "--hsv-high", "110,255,255"], "no pixel lies in the HSV range"),
])
def test_bad_images(runner, tmp_path: Path, kind, extra, msg):
    p = tmp_path / f"{kind}.png"
    cv2.imwrite(str(p), np.full((50, 50), 128 if kind == "grey" else 0, dtype=np.uint8))
    out = tmp_path / "o.png"
    r = runner.invoke(app, ["score-cut", str(p), "--scale", "1e-3", "--center", "0.025,0.025", *extra,
                            "--overlay", str(out)])
    assert r.exit_code == 1
    assert msg in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.output
    assert not out.exists()

def test_bad_overlay_name(runner, tmp_path: Path):
    r = runner.invoke(app, ["score-cut", str(ring_csv(tmp_path / "c.csv", 25.0, n=64)), "--center", "0,0",
                            "--overlay", str(tmp_path / "o.gif")])
    assert r.exit_code == 2 and "--overlay" in r.stderr
    assert not (tmp_path / "o.gif").exists()


def test_missing_file(runner, tmp_path: Path):
    r = runner.invoke(app, ["score-cut", str(tmp_path / "nope.csv"), "--center", "0,0"])
    assert r.exit_code == 2 and "no such file" in r.stderr


def test_sample_data_matches_ground_truth(runner, sample_data: Path):
    d = sample_data / "score"
    truth = json.loads((d / "GROUND_TRUTH.json").read_text())["cuts"]
    for name, t in truth.items():
        args = ["score-cut", str(d / name), "--center", ",".join(map(str, t["center"])), "--json"]
        if "scale" in t:
            args += ["--scale", str(t["scale"])]
        if "hsv_low" in t:
            args += ["--hsv-low", ",".join(map(str, t["hsv_low"])), "--hsv-high", ",".join(map(str, t["hsv_high"]))]
        r = runner.invoke(app, args)
        assert r.exit_code == 0, (name, r.output)
        tol = 0.05 if name.endswith(".csv") else 0.5
        assert json.loads(r.stdout)["q_raw"] == pytest.approx(t["q_raw"], abs=tol), name
