"""``--jobs``, ``--keep-going``, ``--scheduler`` and ``-o DIR/`` through the CLI, on real JIGSAWS files."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from surgcli import schema, tables
from surgcli.cli import app
from surgcli.ingest import ingest
from surgcli.parallel import Execution

JIGSAWS_DEMOS = ["Knot_Tying_B001", "Knot_Tying_D004", "Knot_Tying_I004",
                 "Suturing_B002", "Suturing_D005", "Suturing_H002"]


def run_ok(runner, args):
    r = runner.invoke(app, [str(a) for a in args])
    assert r.exit_code == 0, r.output
    return r


def same_table(a: Path, b: Path) -> None:
    """The same table data (Arrow values and types, in order) and the same metadata."""
    ta, ma = tables.read_arrow(a)
    tb, mb = tables.read_arrow(b)
    assert ta.schema.remove_metadata().equals(tb.schema.remove_metadata())
    assert ta.equals(tb)
    assert ma == mb


@pytest.fixture(scope="module")
def jigsaws_jobs1(jigsaws_root, tmp_path_factory):
    from tests.helpers import SurgRunner

    out = tmp_path_factory.mktemp("j1") / "j1.parquet"
    r = SurgRunner().invoke(app, ["ingest", str(jigsaws_root), "-o", str(out), "--jobs", "1"])
    assert r.exit_code == 0, r.output
    return out


def test_ingest_jobs_2_equals_jobs_1_on_the_jigsaws_root(runner, jigsaws_root, jigsaws_jobs1, tmp_path):
    run_ok(runner, ["ingest", jigsaws_root, "-o", tmp_path / "j2.parquet", "--jobs", "2"])
    same_table(jigsaws_jobs1, tmp_path / "j2.parquet")
    t = tables.read_table(tmp_path / "j2.parquet")
    assert list(dict.fromkeys(t.df["demo"])) == JIGSAWS_DEMOS
    # Known answer: one row per line of each kinematics file.
    n = sum(len(p.read_text().splitlines()) for p in sorted(jigsaws_root.glob("*/kinematics/AllGestures/*.txt")))
    assert len(t.df) == n


def test_streamed_ingest_equals_the_in_memory_library_path(jigsaws_root, jigsaws_jobs1, tmp_path):
    table = ingest([jigsaws_root])
    tables.write_table(table.df, table.meta, tmp_path / "mem.parquet")
    same_table(jigsaws_jobs1, tmp_path / "mem.parquet")
    par = ingest([jigsaws_root], execution=Execution(jobs=2))
    assert par.df.equals(table.df) and par.meta == table.meta


def test_jobs_0_and_a_dataset_folder_give_the_same_table(runner, jigsaws_root, jigsaws_jobs1, tmp_path):
    run_ok(runner, ["ingest", jigsaws_root, "-o", f"{tmp_path}/ds/", "-j", "0"])
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == sorted(
        ["_surgcli.json"] + [f"demo={d}" for d in JIGSAWS_DEMOS])
    same_table(jigsaws_jobs1, tmp_path / "ds")
    r = run_ok(runner, ["info", tmp_path / "ds"])  # other commands read the folder as it is
    assert "demonstrations" in r.output


def test_jobs_2_to_stdout(runner, jigsaws_root, jigsaws_jobs1):
    r = runner.invoke(app, ["ingest", str(jigsaws_root / "Knot_Tying"), "-j", "2"])
    assert r.exit_code == 0, r.stderr
    got = pq.read_table(io.BytesIO(r.stdout_bytes)).to_pandas()
    want = tables.read_table(jigsaws_jobs1).df
    want = want[want["demo"].str.startswith("Knot_Tying")].reset_index(drop=True)
    assert got.equals(want)


@pytest.fixture()
def corrupt_root(jigsaws_root, tmp_path):
    """A JIGSAWS root whose Suturing_D005 kinematics has a non-number on line 100."""
    root = tmp_path / "jig"
    for src in jigsaws_root.rglob("*"):
        if src.is_dir() or src.suffix == ".avi":
            continue
        dest = root / src.relative_to(jigsaws_root)
        dest.parent.mkdir(parents=True, exist_ok=True)
        if src.name == "Suturing_D005.txt" and "kinematics" in src.parts:
            lines = src.read_text().splitlines(keepends=True)
            lines[99] = lines[99].replace(lines[99].split()[3], "garbage", 1)
            dest.write_text("".join(lines))
        else:
            dest.symlink_to(src)
    return root


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_one_corrupt_recording_fails_the_run_naming_it(runner, corrupt_root, tmp_path, jobs):
    out = tmp_path / "out.parquet"
    r = runner.invoke(app, ["ingest", str(corrupt_root), "-o", str(out), "-j", jobs])
    assert r.exit_code == 1
    errors = [e for e in r.stderr.strip().splitlines() if e.startswith("surg: error: ")]
    assert len(errors) == 1 and r.stderr.strip().splitlines()[-1] == errors[0]
    assert "Suturing_D005.txt:100: column 4: expected a number, found 'garbage'" in errors[0]
    assert not out.exists() and list(tmp_path.glob(".out*")) == []


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_keep_going_skips_the_corrupt_recording_writes_the_rest_and_exits_1(runner, corrupt_root, jigsaws_jobs1,
                                                                          tmp_path, jobs):
    out = tmp_path / "out.parquet"
    r = runner.invoke(app, ["ingest", str(corrupt_root), "-o", str(out), "-j", jobs, "--keep-going"])
    assert r.exit_code == 1
    err = r.stderr.strip().splitlines()
    assert any(e.startswith("surg: warning: skipped Suturing_D005:") for e in err)
    assert err[-1] == ("surg: error: 1 of 6 recordings failed and were skipped (--keep-going): Suturing_D005; "
                       "the rest were written")
    got = tables.read_table(out)
    assert list(dict.fromkeys(got.df["demo"])) == [d for d in JIGSAWS_DEMOS if d != "Suturing_D005"]
    want = tables.read_table(jigsaws_jobs1).df
    want = want[want["demo"] != "Suturing_D005"].reset_index(drop=True)
    assert got.df.equals(want)
    assert set(got.meta["demos"]) == set(want["demo"])


def test_bad_jobs_and_missing_dask_are_usage_errors(runner, jigsaws_root, tmp_path, monkeypatch):
    out = tmp_path / "x.parquet"
    r = runner.invoke(app, ["ingest", str(jigsaws_root), "-o", str(out), "--jobs", "-1"])
    assert r.exit_code == 2 and not out.exists()
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = runner.invoke(app, ["ingest", str(jigsaws_root), "-o", str(out), "--scheduler", "tcp://127.0.0.1:8786"])
    assert r.exit_code == 2 and not out.exists()
    assert r.stderr.strip().splitlines() == [
        "surg: error: --scheduler tcp://127.0.0.1:8786: running on a Dask cluster needs dask.distributed; "
        "install surgcli[dask] (pip install 'surgcli[dask]')"]


def test_ingest_on_a_local_dask_cluster_equals_local(runner, jigsaws_root, jigsaws_jobs1, cluster, tmp_path,
                                                     monkeypatch):
    run_ok(runner, ["ingest", jigsaws_root, "-o", tmp_path / "d.parquet", "--scheduler", cluster])
    same_table(jigsaws_jobs1, tmp_path / "d.parquet")
    monkeypatch.setenv("SURG_SCHEDULER", cluster)
    run_ok(runner, ["ingest", jigsaws_root, "-o", f"{tmp_path}/dd/"])
    same_table(jigsaws_jobs1, tmp_path / "dd")


# --- RLDS ---------------------------------------------------------------------------

def rlds_dataset(root: Path, lengths=(1, 40, 57, 12, 33, 5), shards: int = 3) -> Path:
    """A synthetic RLDS dataset: 4-D state with s[t+1] = s[t] + a[t], over several shards."""
    import numpy as np

    from surgcli.formats import rlds

    rng = np.random.default_rng(3)
    eps = []
    for e, n in enumerate(lengths):
        a = rng.normal(size=(n, 4)).astype(np.float32)
        s = np.cumsum(np.vstack([rng.normal(size=(1, 4)), a[:-1]]), axis=0).astype(np.float32)
        eps.append({"steps": {"observation": {"state": s}, "action": a,
                              "language_instruction": [f"task {e}"] * n,
                              "is_first": np.arange(n) == 0, "is_last": np.arange(n) == n - 1},
                    "episode_metadata": {"episode_id": e}})
    out = root / "synth" / "1.0.0"
    rlds.write_dataset(out, "synth", {"train": eps}, shards=shards)
    return out


def test_ingest_rlds_jobs_2_equals_jobs_1(runner, tmp_path):
    src = rlds_dataset(tmp_path)
    run_ok(runner, ["ingest", src, "-o", tmp_path / "r1.parquet", "-j", "1"])
    run_ok(runner, ["ingest", src, "-o", tmp_path / "r2.parquet", "-j", "2"])
    run_ok(runner, ["ingest", src, "-o", f"{tmp_path}/rds/", "-j", "2"])
    same_table(tmp_path / "r1.parquet", tmp_path / "r2.parquet")
    same_table(tmp_path / "r1.parquet", tmp_path / "rds")
    df = tables.read_table(tmp_path / "r2.parquet").df
    assert list(dict.fromkeys(df["demo"])) == [f"train/{i}" for i in range(6)]
    assert len(df) == 1 + 40 + 57 + 12 + 33 + 5


# --- learn-dmp ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def jigsaws_segments(jigsaws_jobs1, tmp_path_factory):
    from surgcli.segmentation import segment

    demos = tables.read_table(jigsaws_jobs1)
    segs = segment(demos.df, "annotations")
    out = tmp_path_factory.mktemp("segs") / "segs.parquet"
    tables.write_table(segs, schema.new_metadata("segments"), out)
    return out


def test_learn_dmp_jobs_2_equals_jobs_1_byte_for_byte(runner, jigsaws_jobs1, jigsaws_segments, tmp_path):
    base = ["learn-dmp", jigsaws_jobs1, jigsaws_segments, "--arm", "psmr"]
    run_ok(runner, [*base, "-o", tmp_path / "l1.json", "-j", "1"])
    run_ok(runner, [*base, "-o", tmp_path / "l2.json", "-j", "2"])
    a = (tmp_path / "l1.json").read_bytes()
    assert a == (tmp_path / "l2.json").read_bytes()
    from surgcli.library import read_library

    lib = read_library(tmp_path / "l2.json")
    assert len(lib.actions) == len(tables.read_table(jigsaws_segments).df)  # one action per segment


def test_learn_dmp_streams_demo_chunks_and_the_library_does_not_depend_on_them(jigsaws_jobs1, jigsaws_segments,
                                                                                tmp_path, monkeypatch):
    # bounded memory: learn-dmp reads the demonstrations a chunk of demos at a time (only the
    # pose and jaw columns), and the library is the same bits as the whole table fitted at once
    from surgcli import dmp
    from surgcli.dmp import pipeline
    from surgcli.library import write_library

    seen = []
    real = pipeline.iter_chunks

    def spy(*args, **kwargs):
        for chunk in real(*args, **kwargs):
            seen.append((chunk.df["demo"].nunique(), list(chunk.df.columns)))
            yield chunk

    monkeypatch.setattr(pipeline, "iter_chunks", spy)  # where learn_dmp looks it up
    dmp.learn_dmp(jigsaws_jobs1, jigsaws_segments, tmp_path / "c1.json", demos_per_chunk=1)
    assert [n for n, _ in seen] == [1] * len(JIGSAWS_DEMOS)
    assert all(c in ("demo", "frame", "t") or c.rpartition("_")[2] in schema.SETPOINT_FIELDS
               for c in seen[0][1])
    assert "psmr_vx" not in seen[0][1] and "gesture" not in seen[0][1]
    dmp.learn_dmp(jigsaws_jobs1, jigsaws_segments, tmp_path / "c4.json", demos_per_chunk=4,
                  execution=Execution(jobs=2))
    whole = dmp.fit_actions(tables.read_table(jigsaws_jobs1).df, tables.read_table(jigsaws_segments).df)
    whole.meta = {"demonstrations": str(jigsaws_jobs1), "segments": str(jigsaws_segments)}
    write_library(whole, tmp_path / "whole.json")
    a = (tmp_path / "c1.json").read_bytes()
    assert a == (tmp_path / "c4.json").read_bytes() == (tmp_path / "whole.json").read_bytes()
    # actions come in segment order, whatever order the demos stream in
    segs = tables.read_table(jigsaws_segments)
    rev = segs.df.iloc[::-1].reset_index(drop=True)
    tables.write_table(rev, segs.meta, tmp_path / "rev.parquet")
    lib = dmp.learn_dmp(jigsaws_jobs1, tmp_path / "rev.parquet", tmp_path / "rev.json", arm="psmr",
                        demos_per_chunk=2)
    assert lib.names() == [f"{d}/{i}" for d, i in zip(rev["demo"], rev["index"], strict=True)]


def test_learn_dmp_reads_a_partitioned_dataset(runner, jigsaws_jobs1, jigsaws_segments, tmp_path):
    t = tables.read_table(jigsaws_jobs1)
    tables.write_table(t.df, t.meta, f"{tmp_path}/demos/")
    base = ["learn-dmp", "--arm", "psml", "--labels", "G1,G2"]
    run_ok(runner, [base[0], jigsaws_jobs1, jigsaws_segments, *base[1:], "-o", tmp_path / "f.json"])
    run_ok(runner, [base[0], tmp_path / "demos", jigsaws_segments, *base[1:], "-o", tmp_path / "d.json", "-j", "2"])
    import json

    a, b = json.loads((tmp_path / "f.json").read_text()), json.loads((tmp_path / "d.json").read_text())
    a.get("meta", {}).pop("demonstrations", None)
    b.get("meta", {}).pop("demonstrations", None)
    assert a == b


def test_learn_dmp_on_a_local_dask_cluster_equals_local(runner, jigsaws_jobs1, jigsaws_segments, cluster, tmp_path):
    base = ["learn-dmp", jigsaws_jobs1, jigsaws_segments, "--arm", "psml"]
    run_ok(runner, [*base, "-o", tmp_path / "l1.json"])
    run_ok(runner, [*base, "-o", tmp_path / "ld.json", "--scheduler", cluster])
    assert (tmp_path / "l1.json").read_bytes() == (tmp_path / "ld.json").read_bytes()


# --- segment ------------------------------------------------------------------------

@pytest.mark.parametrize("method", [["--method", "motion"], ["--method", "annotations"]])
def test_segment_jobs_2_equals_jobs_1(runner, jigsaws_jobs1, tmp_path, method):
    run_ok(runner, ["segment", jigsaws_jobs1, *method, "-o", tmp_path / "s1.parquet"])
    run_ok(runner, ["segment", jigsaws_jobs1, *method, "-o", tmp_path / "s2.parquet", "-j", "2"])
    same_table(tmp_path / "s1.parquet", tmp_path / "s2.parquet")
    got = set(tables.read_table(tmp_path / "s2.parquet").df["demo"])
    # annotations: the two trials without a transcription have no segments
    assert got == (set(JIGSAWS_DEMOS) if "motion" in method else set(JIGSAWS_DEMOS) - {"Knot_Tying_I004",
                                                                                         "Suturing_H002"})


def test_segment_streams_demo_chunks_with_one_pool(jigsaws_jobs1, tmp_path, monkeypatch):
    # bounded memory: the demonstrations are read a chunk at a time and all chunks feed one
    # stream of per-demo tasks; the table does not depend on the chunking or on --jobs
    from surgcli import parallel
    from surgcli.segmentation import segment_file

    seen, pools = [], []
    real_chunks, real_pool = tables.iter_chunks, parallel._PoolSubmitter

    def spy(*args, **kwargs):
        for chunk in real_chunks(*args, **kwargs):
            seen.append(chunk.df["demo"].nunique())
            yield chunk

    class CountedPool(real_pool):
        def __init__(self, workers):
            pools.append(workers)
            super().__init__(workers)

    monkeypatch.setattr(tables, "iter_chunks", spy)
    monkeypatch.setattr(parallel, "_PoolSubmitter", CountedPool)
    segment_file(jigsaws_jobs1, tmp_path / "c1.parquet", method="motion", demos_per_chunk=1,
                 execution=Execution(jobs=2))
    assert seen == [1] * len(JIGSAWS_DEMOS) and pools == [2]
    segment_file(jigsaws_jobs1, tmp_path / "whole.parquet", method="motion")
    same_table(tmp_path / "c1.parquet", tmp_path / "whole.parquet")


def test_segment_keep_going_skips_a_demo_without_gripper_values(runner, jigsaws_jobs1, tmp_path):
    t = tables.read_table(jigsaws_jobs1)
    df = t.df.copy()
    df.loc[df["demo"] == "Suturing_B002", "psml_jaw"] = float("nan")  # nothing to segment phases on
    tables.write_table(df, t.meta, tmp_path / "bad.parquet")
    args = ["segment", str(tmp_path / "bad.parquet"), "--method", "phases", "--gripper", "psml_jaw",
            "-o", str(tmp_path / "p.parquet")]
    r = runner.invoke(app, args)
    assert r.exit_code == 1 and not (tmp_path / "p.parquet").exists()
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("surg: error: ") and "'Suturing_B002'" in last and "no finite values" in last
    r = runner.invoke(app, [*args, "--keep-going", "-j", "2"])
    assert r.exit_code == 1
    assert r.stderr.strip().splitlines()[-1] == ("surg: error: 1 of 6 demos failed and were skipped "
                                                 "(--keep-going): Suturing_B002; the rest were written")
    got = tables.read_table(tmp_path / "p.parquet").df
    assert sorted(set(got["demo"])) == sorted(d for d in JIGSAWS_DEMOS if d != "Suturing_B002")
    good = df[df["demo"] != "Suturing_B002"]
    tables.write_table(good, t.meta, tmp_path / "good.parquet")
    run_ok(runner, ["segment", tmp_path / "good.parquet", "--method", "phases", "--gripper", "psml_jaw",
                    "-o", tmp_path / "g.parquet"])
    assert tables.read_table(tmp_path / "g.parquet").df.equals(got)


# --- the README's cluster run, on loopback -------------------------------------------

def readme_cluster_block() -> list[str]:
    import re

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = text[text.index("### Every core, larger-than-memory data and a Dask cluster"):]
    block = re.search(r"```bash\n(.*?)```", section, flags=re.S).group(1)
    joined = re.sub(r"\\\n\s*", " ", block)
    return [ln.split("  #")[0].split(" # ")[0].strip() for ln in joined.splitlines()
            if ln.strip() and not ln.strip().startswith("#")]


START_S = 300  # generous: importing distributed and starting a scheduler is slow on a loaded 2-core machine


def _wait_for_file(path: Path, proc) -> None:
    """Wait until ``proc`` has written ``path``; fail at once if it died, or after START_S."""
    import time

    t_end = time.monotonic() + START_S
    while not (path.exists() and path.stat().st_size):
        assert proc.poll() is None, f"the Dask scheduler exited with {proc.returncode} before writing {path}"
        assert time.monotonic() < t_end, f"the Dask scheduler wrote no {path} in {START_S} s"
        time.sleep(0.1)


def test_the_readme_cluster_run_works_on_loopback(runner, tmp_path, sample_data):
    """`dask scheduler` / `dask worker` (as two hosts) / `surg … --scheduler`, as the README says."""
    import json
    import shlex
    import shutil
    import subprocess

    pytest.importorskip("distributed", reason="dask.distributed is not installed (optional extra surgcli[dask])")
    bindir = Path(sys.executable).parent
    dask = shutil.which("dask", path=str(bindir))
    if dask is None:
        pytest.skip("the dask command is not installed")
    lines = readme_cluster_block()
    assert [ln.split()[:2] for ln in lines[:3]] == [["dask", "scheduler"], ["dask", "worker"], ["dask", "worker"]]
    shared = tmp_path / "shared"
    (shared / "out").mkdir(parents=True)
    (shared / "jigsaws").symlink_to(sample_data / "jigsaws")
    sched_file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    loop = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]  # every server on loopback
    procs = [subprocess.Popen([dask, "scheduler", *loop, "--port", "0", "--scheduler-file", str(sched_file)],
                              **quiet)]
    try:
        _wait_for_file(sched_file, procs[0])
        address = json.loads(sched_file.read_text())["address"]
        for line in lines[1:3]:  # the two "hosts": one worker process each, on loopback
            args = shlex.split(line)[2:]
            args = [a for a in args if not a.startswith("tcp://")]
            k = args.index("--nworkers")
            args[k:k + 2] = ["--no-nanny"]  # one worker process per "host": quicker to start and stop here
            procs.append(subprocess.Popen([dask, "worker", "--scheduler-file", str(sched_file), *loop, *args],
                                          **quiet))
        from distributed import Client

        with Client(address, timeout=START_S) as c:
            c.wait_for_workers(2, timeout=START_S)
        for line in lines[3:]:  # the surg commands, in this process
            cmd = line.replace("tcp://hostA:8786", address).replace("/shared", str(shared))
            assert cmd.startswith("surg ")
            r = runner.invoke(app, shlex.split(cmd)[1:])
            assert r.exit_code == 0, f"{cmd}\n{r.output[-2000:]}"
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:  # clean-up only: a server slow to stop is killed, which no assertion depends on
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    # the same library as a local run on the same files
    out = shared / "out"
    local = tmp_path / "local.json"
    run_ok(runner, ["learn-dmp", out / "demos", out / "segments.parquet", "-o", local])
    assert (out / "library.json").read_bytes() == local.read_bytes()


# --- eval segments ------------------------------------------------------------------

def test_eval_segments_jobs_2_equals_jobs_1(runner, jigsaws_jobs1, jigsaws_segments, tmp_path):
    run_ok(runner, ["segment", jigsaws_jobs1, "--method", "motion", "-o", tmp_path / "m.parquet"])
    a = run_ok(runner, ["eval", "segments", tmp_path / "m.parquet", jigsaws_segments, "--json"]).stdout
    b = run_ok(runner, ["eval", "segments", tmp_path / "m.parquet", jigsaws_segments, "--json", "-j", "2"]).stdout
    assert a == b
    import json

    assert json.loads(b)["demos"] == 4  # the four transcribed trials


# --- triangulate --------------------------------------------------------------------

@pytest.fixture(scope="module")
def stereo_frames(sample_data, tmp_path_factory):
    from tests.helpers import SurgRunner

    out = tmp_path_factory.mktemp("stereo") / "frames.parquet"
    r = SurgRunner().invoke(app, ["ingest", str(sample_data / "stereo" / "seq"), "--calib",
                                 str(sample_data / "stereo" / "calib.yaml"), "--rate", "30", "-o", str(out)])
    assert r.exit_code == 0, r.output
    return out


def test_triangulate_keep_going_processes_and_dask_equal_threads(runner, stereo_frames, cluster, tmp_path):
    run_ok(runner, ["triangulate", stereo_frames, "-o", tmp_path / "t1.parquet"])
    run_ok(runner, ["triangulate", stereo_frames, "-o", tmp_path / "t2.parquet", "-j", "2", "--keep-going"])
    run_ok(runner, ["triangulate", stereo_frames, "-o", tmp_path / "td.parquet", "--scheduler", cluster])
    same_table(tmp_path / "t1.parquet", tmp_path / "t2.parquet")
    same_table(tmp_path / "t1.parquet", tmp_path / "td.parquet")
    assert tables.read_table(tmp_path / "td.parquet").df["ok"].any()


def test_triangulate_keep_going_skips_a_frame_of_the_wrong_size(runner, sample_data, tmp_path):
    import shutil

    import cv2

    seq = tmp_path / "seq"
    shutil.copytree(sample_data / "stereo" / "seq", seq)
    img = cv2.imread(str(seq / "right" / "002.jpg"))
    cv2.imwrite(str(seq / "right" / "002.jpg"), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))
    calib = sample_data / "stereo" / "calib.yaml"
    run_ok(runner, ["ingest", seq, "--calib", calib, "--rate", "30", "-o", tmp_path / "f.parquet"])
    out = tmp_path / "o.parquet"
    r = runner.invoke(app, ["triangulate", str(tmp_path / "f.parquet"), "-o", str(out)])
    assert r.exit_code != 0 and not out.exists()
    r = runner.invoke(app, ["triangulate", str(tmp_path / "f.parquet"), "-o", str(out), "--keep-going"])
    assert r.exit_code == 1, r.output
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("surg: error: 1 frames failed and were skipped (--keep-going): ") and "frame 2" in last
    assert sorted(set(tables.read_table(out).df["frame"])) == [0, 1, 3]


# --- every command reads a file or a dataset folder ----------------------------------

def test_every_table_reading_command_takes_a_dataset_folder_as_it_takes_the_file(runner, sample_data, tmp_path):
    import json

    import pandas as pd

    files, dirs = tmp_path / "f", tmp_path / "d"
    files.mkdir()
    dirs.mkdir()
    stereo = sample_data / "stereo"
    for out in (files, dirs):
        tail = "/" if out is dirs else ".parquet"
        run_ok(runner, ["ingest", sample_data / "jigsaws", "-o", f"{out}/demos{tail}"])
        run_ok(runner, ["ingest", stereo / "seq", "--calib", stereo / "calib.yaml", "--rate", "30",
                        "-o", f"{out}/frames{tail}"])
        run_ok(runner, ["segment", f"{out}/demos{tail}", "--method", "annotations", "-o", f"{out}/segs{tail}"])
    assert (dirs / "demos" / "_surgcli.json").is_file() and (dirs / "frames").is_dir()

    results = {}
    for base in (files, dirs):
        ext = ".parquet" if base is files else ""
        demos, segs, frames = (str(base / f"{n}{ext}") for n in ("demos", "segs", "frames"))
        r = {
            "info": json.loads(run_ok(runner, ["info", demos, "--json"]).stdout)["demos"],
            "tracking": json.loads(run_ok(runner, ["eval", "tracking", demos, demos, "--select-a", "psml",
                                                   "--select-b", "psmr", "--json"]).stdout)["all"],
            "eval": json.loads(run_ok(runner, ["eval", "segments", segs, segs, "--json"]).stdout)["micro"],
        }
        run_ok(runner, ["learn-dmp", demos, segs, "--arm", "psmr", "-o", base / "lib.json"])
        r["lib"] = [a["weights"] for a in json.loads((base / "lib.json").read_text())["actions"]]
        run_ok(runner, ["triangulate", frames, "-o", base / "needle.parquet"])
        r["needle"] = pd.read_parquet(base / "needle.parquet").to_dict("list")
        run_ok(runner, ["plot", "trajectories", demos, segs, "-o", base / "p.png"])
        r["plot"] = (base / "p.png").stat().st_size > 10_000
        results[base] = r
    assert results[files] == results[dirs]
    assert results[dirs]["plot"] and len(results[dirs]["lib"]) > 0


def test_a_damaged_page_mid_stream_is_one_line_naming_the_file(runner, sample_data, tmp_path):
    # the streaming readers decode a file batch by batch: a page damaged in the middle must still
    # give one line naming the file (not "internal error: OSError …"), exit 1, and no output
    src = tmp_path / "demos.parquet"
    run_ok(runner, ["ingest", sample_data / "jigsaws", "-o", src])
    data = bytearray(src.read_bytes())
    for i in range(len(data) // 4, len(data) // 2):
        data[i] ^= 0x5A
    src.write_bytes(bytes(data))
    segs = sample_data / "score" / "segments.parquet"
    for args, out in ((["segment", src, "--method", "motion"], "s.parquet"),
                      (["learn-dmp", src, segs], "l.json"),
                      (["export", src, "--format", "lerobot-v3.0"], "lr"),
                      (["info", src], None)):
        full = [str(a) for a in args] + (["-o", str(tmp_path / out)] if out else [])
        r = runner.invoke(app, full)
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 1, (args, r.stderr)
        assert len(lines) == 1 and lines[0].startswith(f"surg: error: {src}: not a readable Parquet file"), r.stderr
        assert out is None or not (tmp_path / out).exists()
