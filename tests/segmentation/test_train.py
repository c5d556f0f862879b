"""Class weights of the training loss: known answers, and the loss they weigh."""

from __future__ import annotations

import numpy as np
import pytest

from surgcli.errors import UsageError
from surgcli.segmentation.learn import TrainParams
from surgcli.segmentation.train import class_weights


def test_class_weights_follow_the_inverse_counts_to_the_power():
    labels = [np.array([0, 0, 0, 1]), np.array([-1, 2])]  # counts + 1: 4, 2, 2 and 1 (class 3 absent)
    np.testing.assert_array_equal(class_weights(labels, 4, 0.0), np.ones(4))
    w = class_weights(labels, 4, 0.5)
    assert w.mean() == pytest.approx(1.0)
    assert w[3] / w[0] == pytest.approx(2.0)  # 4 times rarer: twice the weight
    assert w[1] == pytest.approx(w[2])
    w1 = class_weights(labels, 4, 1.0)
    np.testing.assert_allclose(w1 / w1[0], [1.0, 2.0, 2.0, 4.0])


@pytest.mark.parametrize("bad", [-0.1, 2.5, float("nan"), float("inf")])
def test_class_weight_outside_0_2_is_refused(bad):
    with pytest.raises(UsageError, match="class_weight: expected a value in"):
        TrainParams(class_weight=bad)


def test_the_weighted_loss_is_the_weighted_mean_of_the_frames_cross_entropy():
    torch = pytest.importorskip("torch")
    from surgcli.segmentation.train import _loss

    rng = np.random.default_rng(0)
    logits = torch.from_numpy(rng.normal(size=(1, 7, 3)).astype(np.float32))
    y = torch.tensor([[0, 0, 1, 2, -1, 2, 0]])
    w = torch.tensor([0.5, 1.0, 2.0])
    got = float(_loss(torch, [logits], y, smooth=0.0, weight=w))
    lp = torch.log_softmax(logits[0], dim=-1).numpy()
    yy = y[0].numpy()
    keep = yy >= 0
    nll = -lp[np.flatnonzero(keep), yy[keep]]
    wy = w.numpy()[yy[keep]]
    assert got == pytest.approx(float((wy * nll).sum() / wy.sum()), rel=1e-6)
    assert float(_loss(torch, [logits], y, smooth=0.0)) == pytest.approx(float(nll.mean()), rel=1e-6)
