"""`surg segment` through the CLI, checked via the library."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from surgcli.cli import app
from surgcli.segmentation import segment
from surgcli.tables import read_table
from tests.builders import demos_table, write_demos
from tests.helpers import assert_one_error


@pytest.fixture(scope="module")
def demos(tmp_path_factory, sample_data: Path) -> Path:
    from surgcli.ingest import ingest
    from surgcli.tables import write_table

    out = tmp_path_factory.mktemp("seg") / "demos.parquet"
    t = ingest([sample_data / "jigsaws"])
    write_table(t.df, t.meta, out)
    return out


def test_annotations_match_the_library_and_ground_truth(runner, demos: Path, tmp_path: Path, sample_data: Path):
    import json

    out = tmp_path / "ann.parquet"
    r = runner.invoke(app, ["segment", str(demos), "--method", "annotations", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    t = read_table(out, kind="segments")
    want = segment(read_table(demos).df, "annotations")
    pd.testing.assert_frame_equal(t.df.reset_index(drop=True), want.reset_index(drop=True), check_dtype=False)
    assert t.meta["source"]["method"] == "annotations" and t.meta["rate_hz"] == 30.0
    truth = json.loads((sample_data / "jigsaws" / "GROUND_TRUTH.json").read_text())
    checked = 0
    for name, info in truth["trials"].items():
        got = t.df[t.df["demo"] == name]
        assert [list(x) for x in zip(got["start"], got["stop"], got["label"], strict=True)] == \
            info.get("segments", [])
        checked += bool(info.get("segments"))
    assert checked == 3


def test_motion_options_reach_the_library(runner, demos: Path, tmp_path: Path):
    out = tmp_path / "mot.parquet"
    r = runner.invoke(app, ["segment", str(demos), "-m", "motion", "--arm", "psmr", "--min-duration", "1.0",
                            "--threshold", "1.0", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    t = read_table(out, kind="segments")
    want = segment(read_table(demos).df, "motion", arms=["psmr"], min_duration=1.0, threshold=1.0)
    assert t.df[["demo", "start", "stop", "label"]].values.tolist() == \
        want[["demo", "start", "stop", "label"]].values.tolist()
    assert (t.df["arm"] == "psmr").all()
    assert t.meta["source"]["params"]["min_duration"] == 1.0
    assert t.meta["source"]["params"]["window"] == 1.25          # defaults recorded too
    r = runner.invoke(app, ["segment", str(demos), "-m", "motion", "--per-arm", "-o", str(tmp_path / "pa.parquet")])
    assert r.exit_code == 0, r.stderr
    pa = read_table(tmp_path / "pa.parquet").df
    assert set(pa["arm"]) == {"psml", "psmr"}


def test_phases_on_the_clamp_sample(runner, sample_data: Path, tmp_path: Path):
    import json

    out = tmp_path / "ph.parquet"
    src = sample_data / "segment" / "clamp.parquet"
    r = runner.invoke(app, ["segment", str(src), "-m", "phases", "--gripper", "state_3", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    got = read_table(out).df
    truth = json.loads((sample_data / "segment" / "GROUND_TRUTH.json").read_text())
    for name, info in truth.items():
        g = got[got["demo"] == name]
        assert [list(x) for x in zip(g["start"], g["stop"], g["label"], strict=True)] == info["phases"]
    r = runner.invoke(app, ["segment", str(src), "-m", "phases", "--gripper", "state_3", "--hold-frames", "1",
                            "-o", str(tmp_path / "k1.parquet")])
    assert r.exit_code == 0
    assert len(read_table(tmp_path / "k1.parquet").df) > len(got)     # the flicker now splits the transfer


BAD = {
    "no such file": (["segment", "missing.parquet", "-m", "annotations"], 2, "no such file"),
    "unknown method": (["segment", "DEMOS", "-m", "kmeans"], 2, "--method: expected one of annotations"),
    "option of another method": (["segment", "DEMOS", "-m", "motion", "--eps-gap", "0.1"], 2,
                                 "--eps-gap applies to --method phases"),
    "unknown arm": (["segment", "DEMOS", "-m", "motion", "--arm", "psm3"], 2, "--arm psm3: no such arm"),
    "missing gripper column": (["segment", "DEMOS", "-m", "phases", "--gripper", "state_3"], 2,
                               "--gripper state_3: no such column"),
    "bad parameter": (["segment", "DEMOS", "-m", "motion", "--min-duration", "0"], 2, "min_duration"),
    "not demonstrations": (["segment", "SEGS", "-m", "annotations"], 1, "expected a demonstrations table"),
    "not parquet": (["segment", "TEXT", "-m", "annotations"], 1, "not a readable Parquet file"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input(case, runner, demos: Path, tmp_path: Path, sample_data: Path):
    args, code, message = BAD[case]
    text = tmp_path / "x.parquet"
    text.write_text("not parquet\n")
    subst = {"DEMOS": str(demos), "SEGS": str(sample_data / "segment" / "clamp_phases.parquet"), "TEXT": str(text)}
    out = tmp_path / "out.parquet"
    r = runner.invoke(app, [subst.get(a, a) for a in args] + ["-o", str(out)])
    assert_one_error(r, code, message)
    assert not out.exists()
    assert not list(tmp_path.glob(".out.parquet.*"))


def test_readme_tour_commands_run(runner, sample_data: Path, tmp_path: Path, monkeypatch):
    """Every command of the README's `surg segment` tour runs on sample_data (after `make demo`'s ingests)."""
    import shlex

    from surgcli.ingest import ingest
    from surgcli.tables import write_table

    readme = (sample_data.parent / "README.md").read_text()
    section = readme.split("### `surg segment` and `surg eval segments`", 1)[1]
    block = section.split("```sh", 1)[1].split("```", 1)[0]
    commands = [shlex.split(c, comments=True) for c in block.replace("\\\n", " ").splitlines() if c.strip()]
    assert len(commands) >= 6 and all(c[0] == "surg" for c in commands)
    (tmp_path / "sample_data").symlink_to(sample_data)
    (tmp_path / "out").mkdir()
    for src, name in ((sample_data / "jigsaws", "demos"), (sample_data / "rlds" / "suture_sim" / "1.0.0", "rlds")):
        t = ingest([src])
        write_table(t.df, t.meta, tmp_path / "out" / f"{name}.parquet")
    monkeypatch.chdir(tmp_path)
    for cmd in commands:
        r = runner.invoke(app, cmd[1:])
        assert r.exit_code == 0, (cmd, r.stderr)
        if "-o" in cmd:
            assert read_table(cmd[cmd.index("-o") + 1], kind="segments").df.shape[0] > 0


def test_help_defaults_match_the_library():
    """The defaults quoted in `surg segment --help` ([x]) are those of MotionParams / PhaseParams."""
    import re
    from dataclasses import fields

    import typer

    from surgcli.segmentation import MotionParams, PhaseParams

    defaults = {f.name: f.default for cls in (MotionParams, PhaseParams) for f in fields(cls)}
    quoted = 0
    for p in typer.main.get_command(app).commands["segment"].params:
        m = re.search(r"\[(-?[0-9.]+)\]\.?$", p.help or "")
        if m:
            assert float(m.group(1)) == defaults[p.name], p.name
            quoted += 1
    assert quoted >= 12


def test_stdin_to_stdout(runner, demos: Path):
    import io

    import pyarrow.parquet as pq

    r = runner.invoke(app, ["segment", "-", "-m", "annotations", "-o", "-"], input=demos.read_bytes())
    assert r.exit_code == 0, r.stderr
    table = pq.read_table(io.BytesIO(r.stdout_bytes))
    assert b"surgcli" in table.schema.metadata
    assert table.num_rows == len(segment(read_table(demos).df, "annotations"))


def test_segment_streams_chunks_of_demos_with_the_same_result(tmp_path, monkeypatch):
    """A table of many demos is segmented chunk by chunk (bounded memory), equal to one pass."""
    import numpy as np
    import pandas as pd

    from surgcli import tables
    from surgcli.cli import app as cli_app
    from surgcli.tables import iter_chunks, read_table
    from tests.helpers import SurgRunner

    demos = write_demos(demos_table(n_demos=9, n=40, names=lambda d: f"d{d}", seed=3,
                                    gesture=np.repeat(["G1", "G2", "G3", "G4"], 10)), tmp_path / "demos.parquet")
    chunks = list(iter_chunks(demos, demos_per_chunk=4))
    assert [c.df["demo"].nunique() for c in chunks] == [4, 4, 1]
    whole = tmp_path / "whole.parquet"
    runner = SurgRunner()
    assert runner.invoke(cli_app, ["segment", str(demos), "--method", "annotations", "-o", str(whole)]).exit_code == 0
    original = tables.iter_chunks
    monkeypatch.setattr(tables, "iter_chunks", lambda p, kind, demos_per_chunk=2, **kw: original(p, kind, 2, **kw))
    chunked = tmp_path / "chunked.parquet"
    assert runner.invoke(cli_app, ["segment", str(demos), "--method", "annotations", "-o", str(chunked)]).exit_code == 0
    pd.testing.assert_frame_equal(read_table(whole).df, read_table(chunked).df)
    assert len(read_table(chunked).df) == 9 * 4
