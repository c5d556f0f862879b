"""The ``lerobot`` input format: our exports come back as their tables; foreign datasets ingest; strict checks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from surgcli import formats
from surgcli.cli import app
from surgcli.errors import DataError, UsageError
from surgcli.formats.jigsaws import GESTURES
from surgcli.formats.lerobot import LeRobotOptions, frames_table, segments_table
from surgcli.ingest import ingest
from surgcli.lerobot import export_lerobot, read_lerobot
from surgcli.schema import new_metadata
from surgcli.segmentation import segment
from surgcli.tables import Table, read_table
from tests.formats import lerobot_fixtures as fx
from tests.helpers import SurgRunner, assert_one_error

VERSIONS = ("2.1", "3.0")
SAMPLE_TABLES = ("score/demos.parquet", "score/rollout.parquet", "score/tcp.parquet", "segment/clamp.parquet",
                 "jigsaws", "rlds/suture_sim/1.0.0")


def _sample(sample_data: Path, name: str) -> Table:
    p = sample_data / name
    return read_table(p) if name.endswith(".parquet") else ingest([p])


def _kept_columns(x: Table, info: dict) -> list[str]:
    """The columns of ``x`` an export carries (docs/lerobot.md, 'The way back in')."""
    s = info["surgcli"]
    recorded = [a["name"] for a in s["action"]["sources"] if a["from"] == a["name"]]
    keep = ["demo", "frame", "t", *s["state"]["columns"], *recorded]
    if s["tasks"]["from"] == "instruction column":
        keep.append("instruction")
    keep += [c for c, f in (("reward", "next.reward"), ("is_terminal", "next.done")) if f in info["features"]]
    return [c for c in x.df.columns if c in keep]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", SAMPLE_TABLES)
def test_ingest_of_export_is_the_table_column_for_column(tmp_path: Path, sample_data: Path, name: str,
                                                         version: str):
    x = _sample(sample_data, name)
    export_lerobot(x, tmp_path / "ds", version=version)
    info = read_lerobot(tmp_path / "ds").info
    y = ingest([tmp_path / "ds"])
    cols = _kept_columns(x, info)
    assert list(y.df.columns) == cols  # the same columns in the same order, nothing invented
    assert list(y.meta["demos"]) == list(dict.fromkeys(x.df["demo"].astype(str)))
    f32 = set(info["surgcli"]["state"]["columns"]) | set(info["surgcli"]["action"]["names"])
    for c in cols:
        want, got = x.df[c].to_numpy(), y.df[c].to_numpy()
        if c in f32:  # state and action are float32 in LeRobot (documented in the export)
            np.testing.assert_array_equal(got, want.astype(np.float32).astype(np.float64), err_msg=c)
        elif c == "t":  # t0 + frame_index / fps: within each episode's recorded clock deviation
            dev = max(e["max_clock_deviation_s"] for e in info["surgcli"]["episodes"])
            np.testing.assert_allclose(got, want, rtol=0, atol=dev + 1e-12)
        else:
            np.testing.assert_array_equal(got, want, err_msg=c)


@pytest.mark.parametrize("version", VERSIONS)
def test_segments_come_back_as_they_went(tmp_path: Path, sample_data: Path, version: str):
    x = ingest([sample_data / "jigsaws"])
    seg = Table(df=segment(x.df, "annotations"), meta=new_metadata("segments"))
    export_lerobot(x, tmp_path / "j", version=version, segments=seg, label_names=GESTURES)
    back = segments_table([tmp_path / "j"])
    pd.testing.assert_frame_equal(back.df, seg.df[back.df.columns].reset_index(drop=True), check_dtype=False)
    clamp = read_table(sample_data / "segment" / "clamp.parquet")
    phases = read_table(sample_data / "segment" / "clamp_phases.parquet")
    export_lerobot(clamp, tmp_path / "c", version=version, segments=phases)
    back = segments_table([tmp_path / "c"]).df
    want = phases.df.reset_index(drop=True)
    assert set(back["method"]) == {"annotations"}  # a LeRobot subtask is an annotation, whatever made it
    pd.testing.assert_frame_equal(back.drop(columns="method"), want[back.columns].drop(columns="method"),
                                  check_dtype=False)


def test_detected_from_meta_info_json(tmp_path: Path, sample_data: Path):
    root = fx.write_foreign_v30(tmp_path / "ds", video=False)
    assert formats.detect(root).name == "lerobot"
    assert formats.detect(sample_data / "rlds" / "suture_sim" / "1.0.0").name == "rlds"


def test_foreign_v30_dataset_ingests(tmp_path: Path):
    root = fx.write_foreign_v30(tmp_path / "ds")
    t = ingest([root])
    df = t.df
    assert list(t.meta["demos"]) == ["episode_000000", "episode_000001", "episode_000002"]
    assert [c for c in df.columns if c not in ("demo", "frame", "t")] == \
        [*fx.STATE_NAMES, *fx.ACTION_NAMES, "instruction", "reward", "is_last"]
    for e, (n, tasks, _f) in enumerate(fx.EPISODES):
        d = df[df["demo"] == f"episode_{e:06d}"]
        np.testing.assert_array_equal(d["frame"], np.arange(n))
        np.testing.assert_allclose(d["t"], np.arange(n) / fx.FPS, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(d[fx.STATE_NAMES].to_numpy(), fx.state_of(e, n).astype(np.float64))
        np.testing.assert_array_equal(d[fx.ACTION_NAMES].to_numpy(), fx.action_of(e, n).astype(np.float64))
        assert d["instruction"].tolist() == tasks
        assert d["reward"].tolist() == [0.0] * (n - 1) + [1.0] and d["is_last"].tolist() == [False] * (n - 1) + [True]
    assert t.meta["rate_hz"] == fx.FPS and t.meta["source"]["written_by"] == "other"


def test_foreign_images_embedded_or_written(tmp_path: Path):
    root = fx.write_foreign_v30(tmp_path / "ds", video=False)
    t = ingest([root], images="embed")
    assert t.df["image_wrist"].tolist() == [fx.png(e, k) for e, (n, _, _) in enumerate(fx.EPISODES) for k in range(n)]
    out = tmp_path / "img"
    t = ingest([root], images=str(out))
    p = Path(t.df["image_wrist"].iloc[8])  # episode 1, frame 2
    assert p == out / "episode_000001" / "wrist" / "000002.png" and p.read_bytes() == fx.png(1, 2)
    fr = frames_table([root], LeRobotOptions(images=str(out))).df
    assert fr["left"].tolist() == t.df["image_wrist"].tolist() and fr["right"].isna().all()


def test_foreign_video_frames_with_shared_file_offsets(tmp_path: Path):
    root = fx.write_foreign_v30(tmp_path / "ds")
    fr = frames_table([root]).df
    video = str(root / "videos" / "observation.images.top" / "chunk-000" / "file-000.mp4")
    assert set(fr["left"]) == {video} and fr["right"].isna().all()
    e2 = fr[fr["demo"] == "episode_000002"]  # data in data file 1, video from 1.1 s of the shared file
    np.testing.assert_array_equal(e2["left_index"], 11 + np.arange(4))
    np.testing.assert_allclose(e2["left_video_t"], 1.1 + np.arange(4) / fx.FPS)
    np.testing.assert_allclose(e2["t"], np.arange(4) / fx.FPS)


def test_foreign_subtasks_become_segments(tmp_path: Path):
    seg = segments_table([fx.write_foreign_v30(tmp_path / "ds", video=False)]).df
    assert seg[["demo", "label", "start", "stop"]].values.tolist() == [
        ["episode_000000", "reach", 0, 3], ["episode_000000", "grasp", 3, 6],
        ["episode_000001", "reach", 0, 2], ["episode_000001", "grasp", 2, 5], ["episode_000002", "lift", 0, 4]]
    np.testing.assert_allclose(seg["t_stop"], [0.3, 0.6, 0.2, 0.5, 0.4])


def test_state_and_action_names_given(tmp_path: Path):
    root = fx.write_foreign_v30(tmp_path / "ds", video=False)
    t = ingest([root], state_names=["a", "b", "c"])
    assert list(t.df.columns[3:9]) == ["a", "b", "c", *fx.ACTION_NAMES]
    with pytest.raises(UsageError, match=r"^`state_names`: expected 3 names .* got 2$"):
        ingest([root], state_names=["a", "b"])
    res = SurgRunner().invoke(app, ["ingest", str(root), "--state-names", "a,b", "-o", str(tmp_path / "o.parquet")])
    assert_one_error(res, 2, "--state-names: expected 3 names")  # the item's name before it, the flag all the same


def _corrupt_frame_index(root: Path) -> str:
    p = root / "data" / "chunk-000" / "file-000.parquet"
    t = pq.read_table(p).to_pandas()
    t.loc[7, "frame_index"] = 5  # episode 1, its second row
    pq.write_table(__import__("pyarrow").Table.from_pandas(t, preserve_index=False), p)
    return f"{p}: episode 1: frame_index 5 at row 1, expected 0..4 in order"


def _corrupt_timestamp(root: Path) -> str:
    p = root / "data" / "chunk-000" / "file-001.parquet"
    t = pq.read_table(p).to_pandas()
    t.loc[2, "timestamp"] = np.float32(0.2 + 3e-4)
    pq.write_table(__import__("pyarrow").Table.from_pandas(t, preserve_index=False), p)
    return f"{p}: episode 2: timestamps"


def _remove_data(root: Path) -> str:
    p = root / "data" / "chunk-000" / "file-001.parquet"
    p.unlink()
    return f"{p}: missing (data of episode 2)"


def _remove_video(root: Path) -> str:
    p = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    t = pq.read_table(p).to_pandas()
    t.loc[2, "videos/observation.images.top/file_index"] = 1  # a video file that is not there
    pq.write_table(__import__("pyarrow").Table.from_pandas(t, preserve_index=False), p)
    v = root / "videos" / "observation.images.top" / "chunk-000" / "file-001.mp4"
    return (f"{root / 'data' / 'chunk-000' / 'file-001.parquet'}: episode 2: its video 'observation.images.top' "
            f"is missing: no file {v}")


def _length_disagrees(root: Path) -> str:
    p = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    t = pq.read_table(p).to_pandas()
    t.loc[2, "length"] = 5
    t.loc[2, "dataset_to_index"] += 1
    pq.write_table(__import__("pyarrow").Table.from_pandas(t, preserve_index=False), p)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["total_frames"] += 1
    (root / "meta" / "info.json").write_text(json.dumps(info))
    return f"{root / 'data' / 'chunk-000' / 'file-001.parquet'}: episode 2: 4 rows, meta/episodes says length 5"


@pytest.mark.parametrize("corrupt", [_corrupt_frame_index, _corrupt_timestamp, _remove_data, _remove_video,
                                     _length_disagrees])
def test_strict_one_line_naming_episode_and_file_lenient_skips(tmp_path: Path, corrupt, runner):
    root = fx.write_foreign_v30(tmp_path / "ds")
    want = corrupt(root)
    with pytest.raises(DataError) as exc:
        ingest([root])
    assert str(exc.value).startswith(want) and "\n" not in str(exc.value)
    r = runner.invoke(app, ["ingest", str(root), "-o", str(tmp_path / "x.parquet")])
    assert r.exit_code == 1 and r.stderr.splitlines()[-1].startswith("surg: error: " + want)
    r = runner.invoke(app, ["ingest", str(root), "--lenient", "-o", str(tmp_path / "y.parquet")])
    assert r.exit_code == 0, r.stderr
    bad = 1 if corrupt is _corrupt_frame_index else 2
    assert f"skipped episode {bad} ({want}" in r.stderr
    kept = read_table(tmp_path / "y.parquet")
    assert f"episode_{bad:06d}" not in set(kept.df["demo"]) and kept.df["demo"].nunique() == 2


def test_total_frames_disagreeing_with_episodes(tmp_path: Path):
    root = fx.write_foreign_v30(tmp_path / "ds", video=False)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["total_frames"] = 99
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DataError, match=r"info.json: total_frames 99, but the episode lengths sum to 15$"):
        ingest([root])


def test_cli_partitions_jobs_side_tables_and_info(tmp_path: Path, runner):
    root = fx.write_foreign_v30(tmp_path / "ds")
    one = tmp_path / "one.parquet"
    r = runner.invoke(app, ["ingest", str(root), "-o", str(one), "--segments-out", str(tmp_path / "seg.parquet"),
                            "--frames-out", str(tmp_path / "fr.parquet")])
    assert r.exit_code == 0, r.stderr
    r = runner.invoke(app, ["ingest", str(root), "-o", str(tmp_path / "parts") + "/", "--jobs", "2"])
    assert r.exit_code == 0, r.stderr
    a, b = read_table(one).df, read_table(tmp_path / "parts").df
    pd.testing.assert_frame_equal(a, b.sort_values(["demo", "frame"]).reset_index(drop=True)[a.columns],
                                  check_dtype=False, check_categorical=False)
    assert read_table(tmp_path / "seg.parquet").df["label"].tolist() == ["reach", "grasp", "reach", "grasp", "lift"]
    assert len(read_table(tmp_path / "fr.parquet").df) == 15
    r = runner.invoke(app, ["info", str(root)])
    assert r.exit_code == 0 and "codebase_version: v3.0" in r.stdout and "episode_000002" in r.stdout
    r = runner.invoke(app, ["ingest", str(root.parent.parent / "nope"), "--segments-out", "s.parquet"])
    assert r.exit_code == 2
    jig = tmp_path / "j.parquet"
    r = runner.invoke(app, ["ingest", str(one), "--format", "rlds", "--segments-out", str(jig)])
    assert r.exit_code == 2 and "--segments-out: only a LeRobot dataset" in r.stderr


def test_v30_to_v21_through_ingest_and_export(tmp_path: Path, sample_data: Path):
    x = ingest([sample_data / "jigsaws"])
    frames = ingest([sample_data / "lerobot" / "video"], format="stereo-video")
    seg = Table(df=segment(x.df, "annotations"), meta=new_metadata("segments"))
    export_lerobot(x, tmp_path / "v30", version="3.0", segments=seg, frames=frames, label_names=GESTURES)
    back = ingest([tmp_path / "v30"])
    fr = frames_table([tmp_path / "v30"])
    assert set(fr.df["left_index"].diff().dropna()) == {1}  # four episodes, one shared file per camera
    export_lerobot(back, tmp_path / "v21", version="2.1", segments=segments_table([tmp_path / "v30"]), frames=fr,
                   label_names=GESTURES)
    a, b = read_lerobot(tmp_path / "v30"), read_lerobot(tmp_path / "v21")
    np.testing.assert_array_equal(a.column("observation.state"), b.column("observation.state"))
    assert a.subtasks == b.subtasks
    np.testing.assert_array_equal(np.array(a.subtasks)[a.column("subtask_index")],
                                  np.array(b.subtasks)[b.column("subtask_index")])
    for e in (0, 3):
        fa, fb = (d.read_frames(e, "observation.images.right").astype(int) for d in (a, b))
        assert fa.shape == fb.shape and np.abs(fa - fb).mean() < 3  # decoded and encoded again (lossy)


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_foreign_datasets_from_an_independent_spec_writer(tmp_path: Path, version: str):
    """tests/doctor/lerobot_spec.py (written for surg doctor, from LeRobot's layout): both versions ingest."""
    from tests.doctor.lerobot_spec import TASKS, write_v21, write_v30

    root = (write_v21 if version == "v2.1" else write_v30)(tmp_path / "ds")
    t = ingest([root])
    files = sorted((root / "data").rglob("*.parquet"))
    data = pd.concat([pq.read_table(f).to_pandas() for f in files], ignore_index=True).sort_values("index")
    state = np.stack(data["observation.state"].to_numpy()).astype(np.float64)
    names = [f"j{i}" for i in range(6)]  # features.*.names; action's are the same, so it keeps action_k
    np.testing.assert_array_equal(t.df[names].to_numpy(), state)
    np.testing.assert_array_equal(t.df[[f"action_{i}" for i in range(6)]].to_numpy(),
                                  np.stack(data["action"].to_numpy()).astype(np.float64))
    np.testing.assert_array_equal(t.df["frame"], data["frame_index"])
    assert t.df["instruction"].tolist() == [TASKS[e % 2] for e in data["episode_index"]]
    assert list(t.meta["demos"]) == [f"episode_{e:06d}" for e in range(3)]


def test_a_dataset_written_again_is_read_again(tmp_path: Path, sample_data: Path):
    x = read_table(sample_data / "segment" / "clamp.parquet")
    export_lerobot(x, tmp_path / "ds", version="3.0")
    assert len(ingest([tmp_path / "ds"]).df) == len(x.df)
    one = Table(df=x.df[x.df["demo"] == x.df["demo"].iloc[0]].reset_index(drop=True), meta=x.meta)
    export_lerobot(one, tmp_path / "ds", version="3.0")  # replaces the folder: the metadata read before is stale
    assert len(ingest([tmp_path / "ds"]).df) == len(one.df)


def test_side_outputs_are_guarded(tmp_path: Path, runner):
    root = fx.write_foreign_v30(tmp_path / "ds", video=False)
    out = tmp_path / "d.parquet"
    r = runner.invoke(app, ["ingest", str(root), "-o", str(out), "--segments-out", str(out)])
    assert r.exit_code == 2 and "--segments-out" in r.stderr and not out.exists()
    tasks = root / "meta" / "tasks.parquet"
    before = tasks.read_bytes()
    r = runner.invoke(app, ["ingest", str(root), "-o", str(out), "--frames-out", str(tasks)])
    assert r.exit_code == 2 and r.stderr.startswith(f"surg: error: --frames-out: {tasks} is inside the input")
    assert tasks.read_bytes() == before and not out.exists()


def test_names_given_rename_our_own_columns_and_timestamps_may_start_late(tmp_path: Path, sample_data: Path):
    x = read_table(sample_data / "segment" / "clamp.parquet")
    export_lerobot(x, tmp_path / "ds", version="2.1")
    t = ingest([tmp_path / "ds"], state_names=["p", "y", "tr", "c"])
    np.testing.assert_array_equal(t.df[["p", "y", "tr", "c"]].to_numpy(),
                                  x.df[[f"state_{i}" for i in range(4)]].to_numpy().astype(np.float32))
    root = fx.write_foreign_v30(tmp_path / "late", video=False)
    p = root / "data" / "chunk-000" / "file-001.parquet"
    tbl = pq.read_table(p).to_pandas()
    tbl["timestamp"] = (tbl["timestamp"] + 5.0).astype(np.float32)  # episode 2 starts at 5 s
    pq.write_table(__import__("pyarrow").Table.from_pandas(tbl, preserve_index=False), p)
    t = ingest([root])
    np.testing.assert_allclose(t.df.loc[t.df["demo"] == "episode_000002", "t"], 5.0 + np.arange(4) / fx.FPS,
                               rtol=0, atol=1e-6)
    seg = segments_table([root]).df
    assert seg["t_start"].iloc[-1] == pytest.approx(5.0) and seg["t_stop"].iloc[-1] == pytest.approx(5.4)
