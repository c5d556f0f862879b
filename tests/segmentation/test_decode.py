"""The decoder: Viterbi against brute force, the transition counts, and a model that carries it."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from surgcli.errors import DataError
from surgcli.segmentation import decode as D
from surgcli.segmentation import model as M
from tests.segmentation.fixtures import synthetic_demos
from tests.segmentation.test_model import _model


def _brute(ls, la, li):
    best, path = -np.inf, None
    for y in itertools.product(range(ls.shape[1]), repeat=len(ls)):
        s = li[y[0]] + ls[0, y[0]] + sum(la[y[t - 1], y[t]] + ls[t, y[t]] for t in range(1, len(y)))
        if s > best + 1e-12:
            best, path = s, y
    return np.array(path)


@pytest.mark.parametrize("seed", range(40))
def test_viterbi_is_the_best_path_by_brute_force(seed):
    rng = np.random.default_rng(seed)
    t, c = rng.integers(1, 6), rng.integers(1, 4)
    ls, la, li = rng.normal(size=(t, c)), np.log(rng.dirichlet(np.ones(c), size=c)), np.log(rng.dirichlet(np.ones(c)))
    got = D.viterbi(ls, la, li)
    score = lambda y: li[y[0]] + ls[0, y[0]] + sum(la[y[k - 1], y[k]] + ls[k, y[k]] for k in range(1, t))  # noqa
    assert score(got) == pytest.approx(score(_brute(ls, la, li)), abs=1e-12)


def test_uniform_transitions_give_the_argmax_and_an_empty_input_an_empty_path():
    rng = np.random.default_rng(0)
    q = rng.dirichlet(np.ones(4), size=50)
    flat = np.full((4, 4), np.log(0.25))
    np.testing.assert_array_equal(D.viterbi(np.log(q), flat, np.log(np.full(4, 0.25))), q.argmax(axis=1))
    assert D.viterbi(np.zeros((0, 4)), flat, flat[0]).shape == (0,)
    np.testing.assert_array_equal(D.decode(q, None), q.argmax(axis=1))


def test_transition_counts_are_laplace_smoothed_frequencies():
    first, trans = D.transition_counts([np.array([0, 0, 1]), np.array([-1, 1, 1]), np.array([-1])], 2)
    np.testing.assert_allclose(np.exp(first), [2 / 4, 2 / 4])  # starts: 0 once, 1 once, plus one each
    np.testing.assert_allclose(np.exp(trans), [[2 / 4, 2 / 4], [1 / 3, 2 / 3]])


def test_a_one_step_flicker_inside_a_gesture_is_decoded_away():
    q = np.tile([0.9, 0.1], (30, 1))
    q[14] = [0.45, 0.55]  # argmax flips here for one step
    first, trans = D.transition_counts([np.r_[np.zeros(30, int), np.ones(30, int)]], 2)
    dec = {"method": "viterbi", "log_initial": first.tolist(), "log_transitions": trans.tolist()}
    assert D.decode(q, {"method": "argmax"})[14] == 1
    np.testing.assert_array_equal(D.decode(q, dec), np.zeros(30))


def _with_decoder(m: M.SegmenterModel, sticky: float = 0.999) -> M.SegmenterModel:
    c = len(m.classes)
    trans = np.full((c, c), (1 - sticky) / (c - 1))
    np.fill_diagonal(trans, sticky)
    h = dict(m.header, decoder={"method": "viterbi", "log_initial": np.log(np.full(c, 1 / c)).tolist(),
                                "log_transitions": np.log(trans).tolist()})
    return M.SegmenterModel(header=h, networks=m.networks)


def test_a_model_with_a_decoder_round_trips_as_version_3_and_labels_by_it(tmp_path):
    m = _with_decoder(_model(classes=("G1", "G2", "G3")))
    df = synthetic_demos(users="A", trials=1, n=301)
    p = tmp_path / "d.npz"
    m.save(p)
    back = M.load(p)
    assert back.header["version"] == 3 and back.header["members"] == 1 and back.decoder == m.decoder
    prob, code = back.label_demo(df)
    np.testing.assert_array_equal(prob, _model(classes=("G1", "G2", "G3")).predict_demo(df))
    s = back.stride(30.0)
    steps = prob[::s]
    expected = D.viterbi(np.log(np.maximum(steps.astype(np.float64), 1e-12)),
                         np.asarray(m.decoder["log_transitions"]), np.asarray(m.decoder["log_initial"]))
    np.testing.assert_array_equal(code, np.repeat(expected, s)[:len(df)])
    runs = lambda c: 1 + int(np.count_nonzero(np.diff(c)))  # noqa: E731
    assert runs(code) <= runs(prob.argmax(axis=1))  # sticky transitions never add a segment here
    assert "labels: Viterbi path" in M.card_text(back.header)


@pytest.mark.parametrize("change, message", [
    (lambda h: h["decoder"].update(method="beam"), "decoder 'beam', expected one of argmax, viterbi"),
    (lambda h: h["decoder"].update(log_initial=[0.0]), r"shapes \(1,\) and \(3, 3\) for 3 classes"),
    (lambda h: h["decoder"]["log_transitions"][0].__setitem__(0, 0.0), "log_transitions: each row must be"),
    (lambda h: h["decoder"].update(log_transitions="x"), "decoder lacks or mangles its log probabilities"),
    (lambda h: h["decoder"]["log_initial"].__setitem__(0, float("nan")), "log_initial: each row must be"),
    (lambda h: h.update(version=2), "with a decoder must be format version 3, not 2"),
])
def test_bad_decoders_are_one_line_data_errors(tmp_path, change, message):
    m = _with_decoder(_model(classes=("G1", "G2", "G3")))
    h = json.loads(json.dumps(dict(m.header, version=3, members=1)))
    change(h)
    arrays = {"header": np.frombuffer(json.dumps(h).encode(), dtype=np.uint8),
              **{f"w0/{k}": v for k, v in m.weights.items()}}
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DataError, match=message) as e:
        M.load(tmp_path / "bad.npz")
    assert "\n" not in str(e.value)
