"""Training (needs torch; skipped without it): a tiny model learns a visible gesture, deterministically."""

from __future__ import annotations

import numpy as np
import pytest

from surgcli.errors import DataError, UsageError
from surgcli.segmentation.crossval import crossval
from surgcli.segmentation.learn import TrainParams, choose_validation, labelled_demos, score_predictions, train_model
from surgcli.segmentation.model import SegmenterModel
from surgcli.segmentation.splits import make_splits
from tests.segmentation.fixtures import synthetic_demos

torch = pytest.importorskip("torch")

TINY = TrainParams(channels=8, stages=2, layers=4, epochs=12, every=4, patience=2, lr=1e-2, rate_hz=10.0, members=1)


@pytest.fixture(scope="module")
def data():
    return labelled_demos(synthetic_demos(users="ABCD"), ["psml", "psmr"])


def test_labelled_range_is_cropped_and_unlabelled_frames_stay_none(data):
    d = data["Task_A001"]
    assert d.offset == 10 and len(d.x) == 290
    assert d.labels[0] is not None


def test_tiny_model_learns_a_gesture_it_can_see_and_is_deterministic(data):
    train = {k: v for k, v in data.items() if not k.startswith("Task_D")}
    test = {k: v for k, v in data.items() if k.startswith("Task_D")}
    val = choose_validation(sorted(train), None, seed=0)
    assert val and all(v[5] == val[0][5] for v in val)
    m1 = train_model(train, TINY, validation=val)
    m2 = train_model(train, TINY, validation=val)
    for k in m1.weights:
        np.testing.assert_array_equal(m1.weights[k], m2.weights[k])
    assert m1.header["training"]["data_sha256"] == m2.header["training"]["data_sha256"]
    assert set(m1.header["training"]["validation_demos"]) == set(val)
    assert m1.header["training"]["refit"] and set(m1.header["training"]["demos"]) == set(train)
    scores = [s["accuracy"] for _, s, _, _ in score_predictions(m1, test)]
    assert np.mean(scores) > 90


def test_refit_is_a_run_on_all_training_demos_as_long_as_the_best_epoch(data):
    train = {k: v for k, v in data.items() if not k.startswith("Task_D")}
    val = choose_validation(sorted(train), None, seed=0)
    held = train_model(train, TrainParams(**{**TINY.__dict__, "refit": False}), validation=val)
    best = held.header["training"]["best_epoch"]
    assert not set(val) & set(held.header["training"]["demos"]) and not held.header["training"]["refit"]
    refit = train_model(train, TINY, validation=val)
    assert refit.header["training"]["best_epoch"] == best
    assert refit.header["training"]["validation_score"] == held.header["training"]["validation_score"]
    direct = train_model(train, TrainParams(**{**TINY.__dict__, "epochs": best}))  # no validation: all epochs
    assert refit.header["normalisation"] == direct.header["normalisation"]
    for k in direct.weights:
        np.testing.assert_array_equal(refit.weights[k], direct.weights[k])


def test_normalisation_comes_from_the_training_demos_only(data):
    train = {k: v for k, v in data.items() if k.startswith("Task_A")}
    m = train_model(train, TrainParams(channels=4, stages=1, layers=2, epochs=1, members=1))
    x = np.concatenate([v.x for v in train.values()]).astype(np.float64)
    np.testing.assert_allclose(m.header["normalisation"]["mean"], x.mean(axis=0), rtol=1e-6, atol=1e-9)


def test_crossval_reports_both_conventions_and_a_confusion_matrix(data):
    splits, _ = make_splits(sorted(data), "louo")
    rep = crossval(data, splits, TINY, folds=[1, 2])
    assert [f["fold"] for f in rep["folds"]] == [1, 2]
    for f in rep["folds"]:
        assert f["group"] not in {v.split("_")[1][0] for v in f["validation"]}
        assert set(f["test"]) == {d for d in data if d[5] == f["group"]}
    m = np.array(rep["confusion"]["matrix"])
    assert m.sum() == sum(int((data[d].labels != None).sum()) for f in rep["folds"] for d in f["test"])  # noqa: E711
    assert rep["confusion"]["classes"] == ["G1", "G2"]
    assert 100 * np.trace(m) / m.sum() == pytest.approx(rep["overall"]["pooled"]["accuracy"])
    assert set(rep["mean_sd"]["per_trial"]["f1@50"]) == {"mean", "sd"}


def test_a_fold_without_training_labels_is_a_data_error(data):
    splits, _ = make_splits(sorted(data), "louo")
    only_test = {k: v for k, v in data.items() if k.startswith("Task_A")}
    with pytest.raises(DataError, match="no training demo has labelled frames"):
        crossval(only_test, splits, TINY, folds=[1])


def test_an_ensemble_is_its_members_each_trained_alone(data):
    train = {k: v for k, v in data.items() if not k.startswith("Task_D")}
    names = sorted(train)
    stages = []
    ens = train_model(train, TrainParams(**{**TINY.__dict__, "members": 2}),
                      validation=lambda seed: choose_validation(names, None, seed),
                      on_epoch=lambda e, loss, v, stage: stages.append(stage))
    assert list(dict.fromkeys(stages)) == ["member 1/2", "member 1/2 refit", "member 2/2", "member 2/2 refit"]
    assert len(ens.networks) == 2 and ens.header["version"] == 3 and ens.header["members"] == 2
    members = ens.header["training"]["members"]
    assert [m["seed"] for m in members] == [0, 1]
    for i, rec in enumerate(members):
        alone = train_model(train, TrainParams(**{**TINY.__dict__, "seed": i}),
                            validation=choose_validation(names, None, i))
        assert rec["validation_demos"] == alone.header["training"]["validation_demos"]
        assert rec["best_epoch"] == alone.header["training"]["best_epoch"]
        assert alone.header["normalisation"] == ens.header["normalisation"]
        for k in alone.weights:
            np.testing.assert_array_equal(ens.networks[i][k], alone.weights[k])
    assert members[0]["validation_demos"] != members[1]["validation_demos"]  # seeds pick other users
    x = data["Task_D001"]
    probs = [SegmenterModel(header=ens.header, networks=[w]).probabilities(x.x, x.rate_hz) for w in ens.networks]
    np.testing.assert_allclose(ens.probabilities(x.x, x.rate_hz), np.mean(probs, axis=0), atol=1e-6)


def test_an_ensemble_without_the_refit_is_refused():
    with pytest.raises(UsageError, match="members: an ensemble needs the refit"):
        TrainParams(members=3, refit=False)
    with pytest.raises(UsageError, match="members: expected >= 1"):
        TrainParams(members=0)


def test_members_in_worker_processes_are_the_networks_trained_here(data):
    from surgcli.parallel import Execution

    train = {k: v for k, v in data.items() if not k.startswith("Task_D")}
    names = sorted(train)
    p = TrainParams(**{**TINY.__dict__, "members": 2, "epochs": 8})
    here = train_model(train, p, validation=lambda seed: choose_validation(names, None, seed))
    there = train_model(train, p, validation=lambda seed: choose_validation(names, None, seed),
                        execution=Execution(jobs=2))
    for a, b in zip(here.networks, there.networks, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    drop = ("seconds",)
    assert ([{k: v for k, v in m.items() if k not in drop} for m in here.header["training"]["members"]]
            == [{k: v for k, v in m.items() if k not in drop} for m in there.header["training"]["members"]])


def test_crossval_in_worker_processes_scores_as_in_one(data):
    from surgcli.parallel import Execution

    splits, _ = make_splits(sorted(data), "louo")
    p = TrainParams(**{**TINY.__dict__, "members": 2, "epochs": 8})
    one = crossval(data, splits, p, folds=[1, 2])
    many = crossval(data, splits, p, folds=[1, 2], execution=Execution(jobs=2))
    for a, b in zip(one["folds"], many["folds"], strict=True):
        assert a["per_demo"] == b["per_demo"] and a["validation"] == b["validation"]
        assert [m["best_epoch"] for m in a["members"]] == [m["best_epoch"] for m in b["members"]]
    assert one["overall"] == many["overall"]


def test_a_viterbi_model_carries_the_training_labels_transitions_and_scores_by_them(data, tmp_path):
    from surgcli.segmentation import decode as dec
    from surgcli.segmentation import model as M
    from surgcli.segmentation.learn import score_predictions, transition_model

    train = {k: v for k, v in data.items() if not k.startswith("Task_D")}
    names = sorted(train)
    p = TrainParams(**{**TINY.__dict__, "decoder": "viterbi"})
    m = train_model(train, p, validation=choose_validation(names, None, 0))
    assert m.decoder == {"method": "viterbi", **transition_model(train, names, m.header)}
    trans = np.exp(np.asarray(m.decoder["log_transitions"]))
    assert np.all(np.diag(trans) > 0.8)  # gestures last many steps: staying is the likely transition
    m.save(tmp_path / "v.npz")
    back = M.load(tmp_path / "v.npz")
    assert back.header["version"] == 3 and len(back.networks) == 1
    test = {k: v for k, v in data.items() if k.startswith("Task_D")}
    for d, _, _, pred in score_predictions(back, test):
        q = back.probabilities(test[d].x, test[d].rate_hz)
        s = back.stride(test[d].rate_hz)
        np.testing.assert_array_equal(pred, np.repeat(dec.decode(q[::s], back.decoder), s)[:len(q)])
    with pytest.raises(UsageError, match="decoder: expected one of argmax, viterbi"):
        TrainParams(decoder="beam")
