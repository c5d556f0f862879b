"""``surg eval repeatability|tracking|insertion|skills`` through the CLI, on sample_data and bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from surgcli.cli import app


@pytest.fixture(scope="module")
def score_dir(sample_data: Path) -> Path:
    d = sample_data / "score"
    if not (d / "GROUND_TRUTH.json").exists():
        pytest.skip("sample_data/score is absent; run scripts/make_sample_data.py")
    return d


@pytest.fixture(scope="module")
def truth(score_dir: Path) -> dict:
    return json.loads((score_dir / "GROUND_TRUTH.json").read_text())


def run_json(runner, *args):
    r = runner.invoke(app, ["eval", *args, "--json"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


def test_repeatability_table_iii(runner, score_dir, truth):
    t = truth["repeatability"]
    d = run_json(runner, "repeatability", str(score_dir / "trials.csv"), "--states", ",".join(t["states"]))
    assert d["rho_pct"] == pytest.approx(t["rho_pct"])
    assert d["decision"] == t["decision"]
    by = {s["state"]: s for s in d["states"]}
    assert [s["state"] for s in d["states"]] == t["states"]
    for name, (k, n) in t["per_state"].items():
        assert (by[name]["successes"], by[name]["attempts"]) == (k, n)
    assert d["quality"]["mean"] == pytest.approx(t["quality_mean"])
    assert d["quality"]["std"] == pytest.approx(t["quality_std"])
    assert d["time_s"]["std"] == pytest.approx(t["time_std_s"])
    assert any("Wilson" in n for n in d["notes"])


def test_repeatability_table_and_notes(runner, score_dir):
    r = runner.invoke(app, ["eval", "repeatability", str(score_dir / "trials.csv"), "--rho-high", "70"])
    assert r.exit_code == 0
    assert "(state machine)\t20\t14\t70.0\t48.1-85.5\taccept" in r.stdout  # 70 % is at the moved rho_H
    assert "surg: note: with 20 trials the 95 % Wilson interval" in r.stderr


def test_tracking_matches_ground_truth(runner, score_dir, truth):
    t = truth["tracking"]
    d = run_json(runner, "tracking", str(score_dir / "needle.csv"), str(score_dir / "tcp.parquet"),
                 "--calibration", ",".join(map(repr, t["calibration"])))
    assert [x["trial"] for x in d["trials"]] == list(t["trials"])
    for row in d["trials"]:
        g = t["trials"][row["trial"]]
        assert row["n"] == g["n"]
        for k in ("d_translation_mean_mm", "d_translation_std_mm"):
            assert row[k] == pytest.approx(g[k], abs=0.005)
        for k in ("d_rotation_mean_deg", "d_rotation_std_deg"):
            assert row[k] == pytest.approx(g[k], abs=0.01)


def test_tracking_table(runner, score_dir, truth):
    cal = ",".join(map(repr, truth["tracking"]["calibration"]))
    r = runner.invoke(app, ["eval", "tracking", str(score_dir / "needle.csv"), str(score_dir / "tcp.parquet"),
                            "--calibration", cal])
    assert r.exit_code == 0
    lines = r.stdout.splitlines()
    assert lines[1].startswith("trial\tn\td_translation_mean_mm")
    assert lines[-1].startswith("all\t732\t")


def test_insertion_matches_hand_computation(runner, score_dir, truth):
    t = truth["insertion"]
    d = run_json(runner, "insertion", str(score_dir / "human.csv"), str(score_dir / "robot.csv"))
    g = {x["group"]: x for x in d["groups"]}
    assert g["robot"]["n"] == 13 and g["robot"]["mean_mm"] == pytest.approx(t["robot"]["mean_mm"])
    assert g["human"]["std_mm"] == pytest.approx(t["human"]["std_mm"])
    assert d["t"] == pytest.approx(t["t"], rel=1e-9)
    assert d["df"] == t["df"]
    assert 0 < d["p"] < 1


def test_insertion_welch_and_names(runner, score_dir):
    d = run_json(runner, "insertion", str(score_dir / "human.csv"), str(score_dir / "robot.csv"), "--welch",
                 "--names", "surgeon,dvrk")
    assert d["test"] == "welch" and [x["group"] for x in d["groups"]] == ["surgeon", "dvrk"]
    assert d["df"] != 24


def test_skills_reproduce_table_i(runner, score_dir, truth):
    t = truth["skills"]
    d = run_json(runner, "skills", str(score_dir / "steps.csv"))
    s = {x["skill"]: x for x in d["skills"]}
    assert s["align"]["mean_px"] == pytest.approx(t["align_pd_mean_px"], abs=0.01)
    assert s["transfer"]["mean_px"] == pytest.approx(t["transfer_pd_mean_px"], abs=0.01)
    assert s["grasp"]["rate_pct"] == pytest.approx(t["grasp_sr_pct"])
    assert s["release"]["rate_pct"] == pytest.approx(t["release_sr_pct"])
    assert [e["align_pd_px"] for e in d["episodes"]] == pytest.approx(t["align_pd_px"], abs=0.01)


def test_skills_table(runner, score_dir):
    r = runner.invoke(app, ["eval", "skills", str(score_dir / "steps.csv"), "--episodes"])
    assert r.exit_code == 0
    assert "grasp\tSR (%)\t9\t88.8889\t8/9" in r.stdout
    assert "# episodes" in r.stdout


def write(p: Path, text: str) -> Path:
    p.write_text(text)
    return p


@pytest.mark.parametrize("args,code,msg", [
    (["repeatability", "{d}/t.csv"], 1, "t.csv:3: column outcome: expected success or failure"),
    (["repeatability", "{d}/missing.csv"], 2, "no such file"),
    (["repeatability", "{d}/ok.csv", "--rho-low", "80"], 2, "rho_L < rho_H"),
    (["tracking", "{d}/p.csv", "{d}/p.csv", "--calibration", "1,2"], 2, "--calibration: expected 7 numbers"),
    (["tracking", "{d}/badq.csv", "{d}/p.csv"], 1, "badq.csv:3: quaternion"),
    (["insertion", "{d}/e.csv", "{d}/e.csv", "--names", "one"], 2, "--names: expected two labels"),
    (["insertion", "{d}/e.csv", "{d}/bad_e.csv"], 1, "bad_e.csv:3: column error_mm"),
    (["skills", "{d}/s.csv"], 1, "s.csv:2: column skill: expected one of align"),
    (["skills", "{d}/s.csv", "--plate", "1,2,3"], 2, "--plate: expected 4 numbers"),
])
def test_bad_inputs(runner, tmp_path: Path, args, code, msg):
    write(tmp_path / "t.csv", "outcome\nsuccess\nperhaps\n")
    write(tmp_path / "ok.csv", "outcome\nsuccess\n")
    write(tmp_path / "p.csv", "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n")
    write(tmp_path / "badq.csv", "t,x,y,z,qx,qy,qz,qw\n0,0,0,0,0,0,0,1\n1,0,0,0,0,0,1,1\n")
    write(tmp_path / "e.csv", "error_mm\n1\n2\n")
    write(tmp_path / "bad_e.csv", "error_mm\n1\nx\n")
    write(tmp_path / "s.csv", "episode,skill,tip_u,tip_v\na,lift,0,0\n")
    r = runner.invoke(app, ["eval", *[a.format(d=tmp_path) for a in args]])
    assert r.exit_code == code, r.output
    assert msg in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""
