"""`surg ingest` and `surg info` through the CLI, checked via the library."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from surgcli.cli import app
from surgcli.tables import read_table
from tests.helpers import SurgRunner, assert_one_error


def test_ingest_sample_and_info(runner, sample_data: Path, tmp_path: Path):
    out = tmp_path / "demos.parquet"
    r = runner.invoke(app, ["ingest", str(sample_data / "jigsaws"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    t = read_table(out, kind="demonstrations")
    assert t.df["demo"].nunique() == 4
    r = runner.invoke(app, ["info", str(out), "--json"])
    assert r.exit_code == 0
    info = json.loads(r.stdout)
    assert info["demos"] == 4 and info["rate_hz"] == 30.0 and info["samples"] == len(t.df)
    assert set(info["arms"]) == {"mtml", "mtmr", "psml", "psmr"}
    assert sum(info["gesture_frames"].values()) == int(t.df["gesture"].notna().sum())


def test_ingest_to_stdout_is_parquet(runner, sample_data: Path):
    r = runner.invoke(app, ["ingest", str(sample_data / "jigsaws" / "Suturing"), "-o", "-"])
    assert r.exit_code == 0
    table = pq.read_table(io.BytesIO(r.stdout_bytes))
    assert b"surgcli" in table.schema.metadata and table.num_rows == 1200


def test_info_reads_stdin(runner, sample_data: Path, tmp_path: Path):
    out = tmp_path / "d.parquet"
    runner.invoke(app, ["ingest", str(sample_data / "jigsaws"), "-o", str(out)])
    r = runner.invoke(app, ["info", "-", "--json"], input=out.read_bytes())
    assert r.exit_code == 0 and json.loads(r.stdout)["demos"] == 4


def test_info_streams_a_demonstrations_table_and_sums_the_chunks(sample_data: Path, tmp_path: Path, monkeypatch):
    # bounded memory: info reads a chunk of demos at a time; a chunk per demo gives the same summary
    from surgcli import info, tables

    out = tmp_path / "d.parquet"
    SurgRunner().invoke(app, ["ingest", str(sample_data / "jigsaws"), "-o", str(out)])
    whole = info.summarize(out)
    real = tables.iter_chunks
    sizes = []

    def one_demo_each(path, kind="demonstrations", demos_per_chunk=64, select=None):
        for chunk in real(path, kind=kind, demos_per_chunk=1, select=select):
            sizes.append(chunk.df["demo"].nunique())
            yield chunk

    monkeypatch.setattr(info, "iter_chunks", one_demo_each)  # info imports it at its top
    assert info.summarize(out) == whole and sizes == [1, 1, 1, 1]
    df = tables.read_table(out).df
    assert whole["gesture_frames"] == {k: int(v) for k, v in df["gesture"].value_counts().items()}
    assert [d["samples"] for d in whole["per_demo"]] == df.groupby("demo", sort=False).size().tolist()


def _trial_copy(sample_data: Path, tmp_path: Path) -> Path:
    root = tmp_path / "jig"
    shutil.copytree(sample_data / "jigsaws", root)
    return root / "Suturing"


BAD_CASES = {
    "wrong column count": ("kin", lambda s: s.replace(s.splitlines()[3], " ".join(s.splitlines()[3].split()[:75]), 1),
                           "Suturing_B001.txt:4: expected 76 columns, found 75"),
    "non-number": ("kin", lambda s: s.replace(s.split()[5], "abc", 1), "expected a number, found 'abc'"),
    "empty file": ("kin", lambda s: "", "empty kinematics file"),
    "NaN": ("kin", lambda s: s.replace(s.split()[0], "nan", 1), "expected a finite number"),
    "bad transcription line": ("tr", lambda s: s + "12 x G1\r\n", "expected 'start end Gk'"),
    "end before start": ("tr", lambda s: "30 20 G1\r\n", "end 20 before start 30"),
    "range past the end": ("tr", lambda s: s + "299 400 G2\r\n", "goes past the last frame 300"),
    "overlap": ("tr", lambda s: s + "10 20 G2\r\n", "overlaps the previous range"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_exit_1_one_line_no_output(runner, sample_data: Path, tmp_path: Path, case: str):
    which, mutate, message = BAD_CASES[case]
    task = _trial_copy(sample_data, tmp_path)
    f = (task / "kinematics" / "AllGestures" / "Suturing_B001.txt") if which == "kin" \
        else (task / "transcriptions" / "Suturing_B001.txt")
    f.write_text(mutate(f.read_text()), newline="")
    out = tmp_path / "out.parquet"
    r = runner.invoke(app, ["ingest", str(task), "-o", str(out)])
    assert_one_error(r, 1, message)
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []


def test_trials_without_transcription_or_meta_row_ingest_with_a_note(runner, jigsaws_root: Path, tmp_path: Path):
    """Suturing_H002 and Knot_Tying_I004 have neither: null gestures, null skill, one note each on stderr."""
    out = tmp_path / "real.parquet"
    r = runner.invoke(app, ["ingest", str(jigsaws_root), "-o", str(out)])
    assert r.exit_code == 0, r.output
    t = read_table(out)
    for trial in ("Suturing_H002", "Knot_Tying_I004"):
        assert f"surg: note: {trial}: no transcription; gestures are null" in r.stderr
        assert f"surg: note: {trial}: no meta-file row; skill and GRS are null" in r.stderr
        assert t.df.loc[t.df["demo"] == trial, "gesture"].isna().all()
        assert t.meta["demos"][trial]["skill"] is None and t.meta["demos"][trial]["grs"] is None
    assert "Suturing_D005: no transcription" not in r.stderr


def test_lenient_reports_counts(runner, sample_data: Path, tmp_path: Path):
    task = _trial_copy(sample_data, tmp_path)
    f = task / "transcriptions" / "Suturing_B001.txt"
    f.write_text(f.read_text() + "299 400 G2\r\n", newline="")
    out = tmp_path / "out.parquet"
    r = runner.invoke(app, ["ingest", str(task), "--lenient", "-o", str(out)])
    assert r.exit_code == 0 and out.exists()
    assert "clipped or skipped 1 transcription lines" in r.stderr


def test_existing_output_untouched_on_failure(runner, sample_data: Path, tmp_path: Path):
    task = _trial_copy(sample_data, tmp_path)
    out = tmp_path / "out.parquet"
    out.write_bytes(b"previous")
    (task / "kinematics" / "AllGestures" / "Suturing_B001.txt").write_text("")
    r = runner.invoke(app, ["ingest", str(task), "-o", str(out)])
    assert r.exit_code == 1 and out.read_bytes() == b"previous"


@pytest.mark.parametrize("args, code, message", [
    (["ingest", "/nonexistent/x"], 2, "no such file or folder"),
    (["ingest", "{tmp}", "--format", "nope"], 2, "unknown format 'nope'"),
    (["ingest", "{tmp}"], 2, "format not recognised"),
    (["info", "/nonexistent.parquet"], 2, "no such file"),
])
def test_usage_errors_exit_2(runner, tmp_path: Path, args, code, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    r = runner.invoke(app, args)
    assert r.exit_code == code, r.output
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_debug_shows_the_traceback_and_keeps_the_exit_code(tmp_path: Path):
    empty = tmp_path / "k.txt"
    empty.write_text("")
    out = tmp_path / "o.parquet"
    base = [sys.executable, "-m", "surgcli"]
    args = ["ingest", str(empty), "--format", "jigsaws", "-o", str(out)]
    plain = subprocess.run([*base, *args], capture_output=True, text=True)
    assert plain.returncode == 1 and "Traceback" not in plain.stderr
    assert plain.stderr.strip().splitlines() == [f"surg: error: {empty}: empty kinematics file "
                                                 "(expected 76 numbers per line)"]
    debug = subprocess.run([*base, "--debug", *args], capture_output=True, text=True)
    assert debug.returncode == 1 and "Traceback (most recent call last)" in debug.stderr
    assert "DataError" in debug.stderr and not out.exists()


def test_info_of_a_segments_table(runner, sample_data: Path, tmp_path: Path):
    demos, seg = tmp_path / "d.parquet", tmp_path / "s.parquet"
    assert runner.invoke(app, ["ingest", str(sample_data / "jigsaws"), "-o", str(demos)]).exit_code == 0
    assert runner.invoke(app, ["segment", str(demos), "--method", "annotations", "-o", str(seg)]).exit_code == 0
    r = runner.invoke(app, ["info", str(seg), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    segs = read_table(seg, kind="segments").df
    assert info["kind"] == "segments" and info["segments"] == len(segs) == sum(info["labels"].values())
    assert info["demos"] == segs["demo"].nunique() and info["methods"] == ["annotations"]


def test_unknown_option_is_usage_error(runner):
    assert runner.invoke(app, ["ingest", "--no-such-option"]).exit_code == 2


def test_help_does_not_import_heavy_modules():
    code = ("import sys; import surgcli.cli; "
            "print(','.join(m for m in ('pandas','pyarrow','scipy','cv2','shapely','matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_python_dash_m_works():
    r = subprocess.run([sys.executable, "-m", "surgcli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("surg ")


def test_export_of_a_demonstrations_table_without_format_says_what_to_do(runner, sample_data: Path, tmp_path: Path):
    demos = tmp_path / "d.parquet"
    runner.invoke(app, ["ingest", str(sample_data / "jigsaws"), "-o", str(demos)])
    r = runner.invoke(app, ["export", str(demos), "-o", str(tmp_path / "x.json")])
    assert r.exit_code == 2 and "give --format lerobot-v2.1" in r.stderr
    assert not (tmp_path / "x.json").exists()


def test_real_process_exits_cleanly_on_refused_parquet(tmp_path: Path):
    """Exit 1 with one line, every time: pyarrow's threads must not abort the process at exit (exit 134)."""
    import numpy as np
    import pandas as pd

    bad = tmp_path / "bad.parquet"
    pd.DataFrame({"demo": ["a"] * 5, "frame": np.arange(5)}).to_parquet(bad)
    for _ in range(8):
        r = subprocess.run([sys.executable, "-m", "surgcli", "info", str(bad)], capture_output=True, text=True)
        assert_one_error(r, 1, alone=True)
        r = subprocess.run([sys.executable, "-m", "surgcli", "info", "-"], input=bad.read_bytes(),
                           capture_output=True)
        assert r.returncode == 1, (r.returncode, r.stderr)
