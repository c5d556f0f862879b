"""`surg splits`, `train-segmenter`, `crossval`, `segment --method model`, `info MODEL`, `plot confusion`."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from surgcli.cli import app
from surgcli.segmentation import model as M
from surgcli.tables import read_table
from tests.helpers import assert_one_error
from tests.segmentation.fixtures import synthetic_demos, write_demos
from tests.segmentation.test_model import _model

TINY = ["--epochs", "6", "--channels", "8", "--rate-hz", "10", "--members", "1"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    p = tmp_path_factory.mktemp("learned") / "demos.parquet"
    write_demos(synthetic_demos(users="ABC"), p)
    return p


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("model") / "m.npz"
    _model().save(p)
    return p


def test_splits_csv_and_parquet_carry_the_same_folds_and_hash(runner, demos, tmp_path):
    r = runner.invoke(app, ["splits", str(demos), "--protocol", "louo", "-o", str(tmp_path / "s.parquet")])
    assert r.exit_code == 0, r.stderr
    assert "3 folds over 6 demos" in r.stderr
    r2 = runner.invoke(app, ["splits", str(demos), "-o", str(tmp_path / "s.csv")])
    a, b = pd.read_parquet(tmp_path / "s.parquet"), pd.read_csv(tmp_path / "s.csv", dtype={"group": str})
    pd.testing.assert_frame_equal(a, b, check_dtype=False)
    import pyarrow.parquet as pq

    from surgcli.segmentation.splits import splits_hash

    meta = json.loads(pq.read_schema(tmp_path / "s.parquet").metadata[b"surgcli"])
    assert meta["hash"] == splits_hash(b) and meta["hash"] in r2.stderr


def test_segment_with_a_model_covers_every_frame(runner, demos, model_file, tmp_path):
    out = tmp_path / "seg.parquet"
    r = runner.invoke(app, ["segment", str(demos), "--method", "model", "--model", str(model_file),
                            "--probabilities", "-o", str(out)])
    assert r.exit_code == 0, r.stderr
    seg = read_table(out, kind="segments").df
    df = read_table(demos).df
    m = M.load(model_file)
    for demo, g in seg.groupby("demo"):
        rows = df[df.demo == demo]
        assert g.start.min() == 0 and g.stop.max() == len(rows)
        assert (g.start.to_numpy()[1:] == g.stop.to_numpy()[:-1]).all()
        prob = m.predict_demo(rows.reset_index(drop=True))
        labels = np.array(m.classes)[prob.argmax(axis=1)]
        for _, s in g.iterrows():
            assert (labels[s.start:s.stop] == s.label).all()
            assert s[f"p_{s.label}"] == pytest.approx(prob[s.start:s.stop, m.classes.index(s.label)].mean(), abs=1e-6)
    assert set(seg.method) == {"model"}


def test_info_prints_the_model_card(runner, model_file):
    r = runner.invoke(app, ["info", str(model_file)])
    assert r.exit_code == 0, r.stderr
    assert "mstcn" in r.stdout and "G1, G2" in r.stdout


def test_bad_models_and_tables_are_one_line_exit_1(runner, demos, model_file, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(model_file.read_bytes()[:100])
    r = runner.invoke(app, ["segment", str(demos), "--method", "model", "--model", str(bad), "-o", "-"])
    assert_one_error(r, 1, "not a readable segmenter model")
    df = read_table(demos).df.drop(columns=["psmr_x"])
    write_demos(df, tmp_path / "lacking.parquet")
    r = runner.invoke(app, ["segment", str(tmp_path / "lacking.parquet"), "--method", "model", "--model",
                            str(model_file), "-o", str(tmp_path / "o.parquet")])
    assert_one_error(r, 1, "psmr_x")
    assert not (tmp_path / "o.parquet").exists()
    r = runner.invoke(app, ["segment", str(demos), "--method", "model", "-o", "-"])
    assert r.exit_code == 2


def test_plot_confusion(runner, tmp_path):
    pytest.importorskip("matplotlib")
    rep = tmp_path / "r.json"
    rep.write_text(json.dumps({"confusion": {"classes": ["G1", "G2"], "matrix": [[8, 2], [1, 9]]}}))
    r = runner.invoke(app, ["plot", "confusion", str(rep), "-o", str(tmp_path / "c.png")])
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    rep.write_text("{}")
    r = runner.invoke(app, ["plot", "confusion", str(rep), "-o", str(tmp_path / "d.png")])
    assert_one_error(r, 1, "not a crossval report")


def test_train_fold_then_crossval_through_the_cli(runner, demos, tmp_path):
    pytest.importorskip("torch")
    splits = tmp_path / "s.parquet"
    assert runner.invoke(app, ["splits", str(demos), "-o", str(splits)]).exit_code == 0
    out = tmp_path / "m.npz"
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), "--splits", str(splits), "--fold", "1",
                            *TINY])
    assert r.exit_code == 0, r.stderr
    m = M.load(out)
    tr = m.header["training"]
    assert not any(d.startswith("Task_A") for d in tr["demos"])  # fold 1 leaves A out
    assert tr["refit"] and set(tr["validation_demos"]) <= set(tr["demos"])  # the refit trains on them too
    held = tmp_path / "held.npz"
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(held), "--splits", str(splits), "--fold", "1",
                            "--no-refit", *TINY])
    assert r.exit_code == 0, r.stderr
    tr = M.load(held).header["training"]
    assert not tr["refit"] and tr["validation_demos"] and not set(tr["validation_demos"]) & set(tr["demos"])
    assert tr["params"]["class_weight"] == 0.0  # the default
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(held), "--class-weight", "0.5", *TINY])
    assert r.exit_code == 0, r.stderr
    assert M.load(held).header["training"]["params"]["class_weight"] == 0.5
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(held), "--class-weight", "-1", *TINY])
    assert_one_error(r, 2, "--class-weight: expected a non-negative number up to 2, got -1")
    rep = tmp_path / "r.json"
    r = runner.invoke(app, ["crossval", str(demos), "--splits", str(splits), "-o", str(rep), "--fold", "1", *TINY])
    assert r.exit_code == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["corrections_used"].startswith("none") and report["folds"][0]["test"][0].startswith("Task_A")
    assert "mean ± sd" in r.stderr


def test_fold_without_training_labels_is_exit_1(runner, demos, tmp_path):
    pytest.importorskip("torch")
    df = read_table(demos).df
    df.loc[~df.demo.str.startswith("Task_A"), "gesture"] = None
    write_demos(df, tmp_path / "d.parquet")
    splits = tmp_path / "s.csv"
    assert runner.invoke(app, ["splits", str(tmp_path / "d.parquet"), "-o", str(splits)]).exit_code == 0
    r = runner.invoke(app, ["train-segmenter", str(tmp_path / "d.parquet"), "-o", str(tmp_path / "m.npz"),
                            "--splits", str(splits), "--fold", "1", *TINY])
    assert_one_error(r, 1, "no training demo has labelled frames")


def _segments_are_the_models_labels(runner, demos, model_file, m, tmp_path):
    """`surg segment --method model` on ``demos``: Task_B001's segments are the runs of the model's labels."""
    seg = tmp_path / "seg.parquet"
    r = runner.invoke(app, ["segment", str(demos), "--method", "model", "--model", str(model_file), "-o", str(seg)])
    assert r.exit_code == 0, r.stderr
    got = read_table(seg, kind="segments").df
    rows = read_table(demos).df.query("demo == 'Task_B001'").reset_index(drop=True)
    expected = np.array(m.classes)[m.label_demo(rows)[1]]
    for _, s in got[got.demo == "Task_B001"].iterrows():
        assert (expected[s.start:s.stop] == s.label).all()


def test_an_ensemble_through_the_cli_segments_info_and_crossval(runner, demos, tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "ens.npz"
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--members", "2", "--seed", "3"])
    assert r.exit_code == 0, r.stderr
    assert "(2 networks)" in r.stderr
    m = M.load(out)
    assert len(m.networks) == 2 and [x["seed"] for x in m.header["training"]["members"]] == [3, 4]
    par = tmp_path / "par.npz"  # the same networks, trained in 2 worker processes
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(par), *TINY, "--members", "2", "--seed", "3",
                            "--jobs", "2"])
    assert r.exit_code == 0, r.stderr
    for x, y in zip(m.networks, M.load(par).networks, strict=True):
        assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    r = runner.invoke(app, ["info", str(out)])
    assert r.exit_code == 0 and "ensemble: 2 networks (seeds 3, 4;" in r.stdout
    _segments_are_the_models_labels(runner, demos, out, m, tmp_path)
    splits = tmp_path / "s.parquet"
    assert runner.invoke(app, ["splits", str(demos), "-o", str(splits)]).exit_code == 0
    rep = tmp_path / "r.json"
    r = runner.invoke(app, ["crossval", str(demos), "--splits", str(splits), "-o", str(rep), "--fold", "2",
                            *TINY, "--members", "2"])
    assert r.exit_code == 0, r.stderr
    fold = json.loads(rep.read_text())["folds"][0]
    assert [x["seed"] for x in fold["members"]] == [0, 1] and fold["best_epoch"] == fold["members"][0]["best_epoch"]
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--members", "2", "--no-refit"])
    assert_one_error(r, 2, "members: an ensemble needs the refit")
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--members", "17"])
    assert_one_error(r, 2, "--members: expected")
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--jobs", "-1"])
    assert_one_error(r, 2, "--jobs: Input should be greater than or equal to 0")


def test_the_epoch_bar_names_the_stage_and_a_refit_shows_no_validation_score(monkeypatch):
    import io
    import sys

    from surgcli.commands._training import epoch_progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    with epoch_progress("train", 6) as update:
        update(3, 0.5, 71.25, None, "member 2/3")
        update(2, 0.25, None, None, "member 2/3 refit")
    text = err.getvalue()
    assert "train member 2/3 refit epoch 2 loss 0.250" in text
    assert "refit epoch 2 loss 0.250 val" not in text  # the refit has no validation score



def test_decoder_viterbi_through_the_cli(runner, demos, tmp_path):
    pytest.importorskip("torch")
    out = tmp_path / "v.npz"
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--decoder", "viterbi"])
    assert r.exit_code == 0, r.stderr
    m = M.load(out)
    assert m.header["version"] == 3 and m.decoder["method"] == "viterbi"
    r = runner.invoke(app, ["info", str(out)])
    assert r.exit_code == 0 and "labels: Viterbi path" in r.stdout
    assert "ensemble:" not in r.stdout and "members" not in m.header["training"]  # one network is no ensemble
    _segments_are_the_models_labels(runner, demos, out, m, tmp_path)
    r = runner.invoke(app, ["train-segmenter", str(demos), "-o", str(out), *TINY, "--decoder", "beam"])
    assert_one_error(r, 2, "--decoder: expected one of argmax, viterbi")
