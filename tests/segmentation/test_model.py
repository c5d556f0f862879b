"""The model file: npz + JSON header, no pickle; bad files are one-line DataErrors; numpy inference."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from surgcli.errors import DataError, UsageError
from surgcli.segmentation import features as F
from surgcli.segmentation import model as M
from surgcli.segmentation import net
from tests.segmentation.fixtures import synthetic_demos


def _model(arms=("psml", "psmr"), classes=("G1", "G2"), seed=0) -> M.SegmenterModel:
    arch = {"name": "mstcn", "stages": 2, "layers": 3, "channels": 4, "dropout": 0.0}
    d = 16 * len(arms)
    rng = np.random.default_rng(seed)
    w = {k: rng.normal(scale=0.3, size=s).astype(np.float32)
         for k, s in net.expected_shapes(arch, d, len(classes)).items()}
    header = {"format": M.FORMAT, "version": M.FORMAT_VERSION, "arch": arch,
              "features": {"set": "psm", "arms": list(arms), "names": F.feature_names(arms)},
              "normalisation": {"mean": [0.0] * d, "std": [1.0] * d}, "classes": list(classes),
              "rate_hz": 10.0, "input_rate_hz": 30.0, "training": {"data_sha256": "0" * 64, "demos": []}}
    return M.SegmenterModel(header=header, networks=[w])


def test_save_load_round_trip_without_pickle(tmp_path):
    m = _model()
    p = tmp_path / "m.npz"
    m.save(p)
    with np.load(p, allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)
    back = M.load(p)
    assert back.header == json.loads(json.dumps(m.header))
    for k, v in m.weights.items():
        np.testing.assert_array_equal(back.weights[k], v)


def test_probabilities_are_one_row_per_input_frame():
    m = _model()
    df = synthetic_demos(users="A", trials=1, n=101)
    p = m.predict_demo(df)
    assert p.shape == (101, 2)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)
    # the network runs at 10 Hz: the 30 Hz frames of one block share the block's output
    assert m.stride(30.0) == 3
    np.testing.assert_array_equal(p[0], p[2])


def _write(path, header, weights):
    arrays = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    arrays.update({f"w/{k}": v for k, v in weights.items()})
    np.savez(path, **arrays)


@pytest.mark.parametrize("change, message", [
    (lambda h, w: h.update(version=99), "format version 99"),
    (lambda h, w: h.update(format="other"), "not a segmenter model"),
    (lambda h, w: h["features"].update(names=["a"] * 32), "other features"),
    (lambda h, w: w.pop("stages.0.inp.weight"), "missing"),
    (lambda h, w: w.update({"stages.0.inp.bias": np.zeros(3, np.float32)}), "has shape"),
    (lambda h, w: h["normalisation"].update(mean=[0.0]), "normalisation"),
])
def test_bad_model_files_are_one_line_data_errors(tmp_path, change, message):
    m = _model()
    h, w = json.loads(json.dumps(m.header)), dict(m.weights)
    change(h, w)
    p = tmp_path / "bad.npz"
    _write(p, h, w)
    with pytest.raises(DataError, match=message) as e:
        M.load(p)
    assert "\n" not in str(e.value)


def test_corrupt_and_pickled_files_are_refused(tmp_path):
    p = tmp_path / "m.npz"
    _model().save(p)
    raw = p.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError, match="not a readable segmenter model"):
        M.load(tmp_path / "cut.npz")
    np.savez(tmp_path / "obj.npz", header=np.array([{"a": 1}], dtype=object))
    with pytest.raises(DataError, match="not a readable segmenter model"):
        M.load(tmp_path / "obj.npz")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(DataError, match="no header"):
        M.load(tmp_path / "empty.npz")


def test_unknown_name_is_a_usage_error():
    with pytest.raises(UsageError, match="no bundled model"):
        M.resolve("no-such-model")


def test_bundled_models_load_and_carry_a_card():
    names = sorted(p.stem for p in M.MODELS_DIR.glob("*.npz"))
    if not names:
        pytest.skip("no bundled model in this tree")
    for name in names:
        m = M.load(name)
        card = m.header["card"]
        assert "Gao" in card["cite"] and "academic" in card["terms"]
        assert M.resolve(name).stat().st_size <= 5 * 2**20
        text = M.card_text(m.header)
        assert "cross-validated" in text and "terms" in text


def _ensemble(k=3) -> M.SegmenterModel:
    members = [_model(seed=s) for s in range(k)]
    header = dict(members[0].header, version=2, members=k)
    return M.SegmenterModel(header=header, networks=[m.weights for m in members])


def test_an_ensemble_averages_its_networks_and_round_trips_as_version_2(tmp_path):
    ens = _ensemble(3)
    df = synthetic_demos(users="A", trials=1, n=101)
    each = [M.SegmenterModel(header=_model().header, networks=[w]).predict_demo(df) for w in ens.networks]
    np.testing.assert_allclose(ens.predict_demo(df), np.mean(each, axis=0), atol=1e-6)
    assert not np.allclose(each[0], each[1])  # the members differ, so the mean is not any one of them
    p = tmp_path / "e.npz"
    ens.save(p)
    with np.load(p, allow_pickle=False) as z:
        assert {k.split("/")[0] for k in z.files} == {"header", "w0", "w1", "w2"}
    back = M.load(p)
    assert back.header["version"] == 2 and back.header["members"] == 3 and len(back.networks) == 3
    for a, b in zip(ens.networks, back.networks, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(back.predict_demo(df), ens.predict_demo(df))


def test_one_network_is_still_written_as_version_1(tmp_path):
    p = tmp_path / "m.npz"
    _model().save(p)
    with np.load(p, allow_pickle=False) as z:
        header = json.loads(z["header"].tobytes())
        assert header["version"] == 1 and "members" not in header
        assert all(k == "header" or k.startswith("w/") for k in z.files)


def _write_v2(path, header, networks, extra=()):
    arrays = {"header": np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)}
    for i, w in enumerate(networks):
        arrays.update({f"w{i}/{k}": v for k, v in w.items()})
    arrays.update({k: np.zeros(1, np.float32) for k in extra})
    np.savez(path, **arrays)


@pytest.mark.parametrize("change, message", [
    (lambda h, n: h.update(members=4), "network 3: weight 'stages.0.inp.weight' missing"),
    (lambda h, n: h.update(members="3"), "'members' is '3'"),
    (lambda h, n: h.update(members=0), "'members' is 0"),
    (lambda h, n: n[1].update({"stages.0.inp.bias": np.full(4, np.nan, np.float32)}), "network 1: weight "
     "'stages.0.inp.bias' holds non-finite values"),
])
def test_bad_ensembles_are_one_line_data_errors(tmp_path, change, message):
    ens = _ensemble(3)
    h, n = json.loads(json.dumps(ens.header)), [dict(w) for w in ens.networks]
    change(h, n)
    _write_v2(tmp_path / "bad.npz", h, n)
    with pytest.raises(DataError, match=message) as e:
        M.load(tmp_path / "bad.npz")
    assert "\n" not in str(e.value)


def test_stray_arrays_are_refused_not_ignored(tmp_path):
    ens = _ensemble(2)
    _write_v2(tmp_path / "e.npz", ens.header, ens.networks, extra=["w2/stages.0.inp.bias"])
    with pytest.raises(DataError, match="unexpected array 'w2/stages.0.inp.bias'"):
        M.load(tmp_path / "e.npz")
    h = dict(ens.header, version=1)
    h.pop("members")
    _write(tmp_path / "v1.npz", h, ens.networks[0])
    with np.load(tmp_path / "v1.npz") as z:
        arrays = dict(z)
    np.savez(tmp_path / "v1x.npz", **arrays, **{"w1/stages.0.inp.bias": np.zeros(4, np.float32)})
    with pytest.raises(DataError, match="unexpected array 'w1/"):
        M.load(tmp_path / "v1x.npz")


def test_card_of_an_ensemble_names_its_members():
    ens = _ensemble(2)
    ens.header["training"] = {"demos": ["a"], "seed": 5, "epochs": 40, "refit": True,
                              "members": [{"seed": 5, "best_epoch": 20}, {"seed": 6, "best_epoch": 15}]}
    text = M.card_text(ens.header)
    assert "ensemble: 2 networks (seeds 5, 6; best epochs 20, 15)" in text and "v2" in text


@pytest.mark.parametrize("name, task", [("jigsaws-suturing", "Suturing"), ("jigsaws-knot-tying", "Knot_Tying")])
def test_bundled_models_label_real_trials_they_were_trained_on(shared_data, name, task):
    """A check of the shipped file, not of generalisation (that is the LOUO of docs/segmentation.md): weights,
    normalisation and feature order of the bundled ensemble still reproduce the labels of three of its trials."""
    from surgcli.ingest import ingest
    from tests.conftest import need_shared

    if not (M.MODELS_DIR / f"{name}.npz").exists():
        pytest.skip("no bundled model in this tree")
    folder = need_shared(shared_data / "jigsaws-full" / task / "kinematics" / "AllGestures")
    files = sorted(p for p in folder.glob("*.txt") if p.stat().st_size)[:3]
    m = M.load(name)
    df = ingest(files).df
    for demo, g in df.groupby("demo"):
        g = g.reset_index(drop=True)
        pred = np.array(m.classes)[m.predict_demo(g).argmax(axis=1)]
        ok = g["gesture"].notna().to_numpy()
        assert (pred[ok] == g["gesture"].to_numpy()[ok]).mean() > 0.85, demo
