"""Training of the gesture segmentation networks (PyTorch, the ``surgcli[learn]`` extra).

Only this module imports torch, and only inside its functions: inference
(:mod:`surgcli.segmentation.net`) is numpy. The modules' ``state_dict`` names
are the weight names of the numpy forward pass.

Loss: per-frame cross entropy over the labelled steps of every stage, plus
(MS-TCN) the truncated mean squared error of the log-probabilities of
consecutive steps, ``λ·mean(min((Δ log p)², τ²))`` with τ = 4 (Farha & Gall
2019), which penalises over-segmentation.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from surgcli.errors import UsageError

#: Cap of the smoothing loss (τ² with τ = 4, as in MS-TCN).
_TAU2 = 16.0


def require_torch() -> Any:
    """Import torch or raise a one-line :class:`UsageError` naming the extra."""
    try:
        import torch
    except ImportError:
        raise UsageError("training needs PyTorch: pip install 'surgcli[learn]' (the CPU build of torch is "
                         "enough; docs/segmentation.md says how to install it)") from None
    return torch


# one piece: the torch module classes live inside it so that torch is imported only to train
def build(arch: Mapping[str, Any], n_inputs: int, n_classes: int) -> Any:
    """The torch module of ``arch`` (weights named as :func:`surgcli.segmentation.net.expected_shapes`)."""
    torch = require_torch()
    nn = torch.nn

    class Residual(nn.Module):  # type: ignore[misc,name-defined]
        def __init__(self, d: int, f: int, drop: float) -> None:
            super().__init__()
            self.dil = nn.Conv1d(f, f, 3, padding=d, dilation=d)
            self.pw = nn.Conv1d(f, f, 1)
            self.drop = nn.Dropout(drop)

        def forward(self, x: Any, mask: Any) -> Any:
            return (x + self.drop(self.pw(torch.relu(self.dil(x))))) * mask

    class DualResidual(nn.Module):  # type: ignore[misc,name-defined]
        """MS-TCN++'s dual dilated layer: dilations ``d`` and ``d2`` side by side, fused by a 1×1 conv."""

        def __init__(self, d: int, d2: int, f: int, drop: float) -> None:
            super().__init__()
            self.dil = nn.Conv1d(f, f, 3, padding=d, dilation=d)
            self.dil2 = nn.Conv1d(f, f, 3, padding=d2, dilation=d2)
            self.fuse = nn.Conv1d(2 * f, f, 1)
            self.drop = nn.Dropout(drop)

        def forward(self, x: Any, mask: Any) -> Any:
            h = torch.relu(self.fuse(torch.cat([self.dil(x), self.dil2(x)], dim=1)))
            return (x + self.drop(h)) * mask

    class Stage(nn.Module):  # type: ignore[misc,name-defined]
        def __init__(self, din: int, f: int, c: int, layers: int, drop: float, dual: bool = False) -> None:
            super().__init__()
            self.inp = nn.Conv1d(din, f, 1)
            self.layers = nn.ModuleList([DualResidual(2 ** i, 2 ** (layers - 1 - i), f, drop) if dual
                                         else Residual(2 ** i, f, drop) for i in range(layers)])
            self.out = nn.Conv1d(f, c, 1)

        def forward(self, x: Any, mask: Any) -> Any:
            h = self.inp(x) * mask
            for layer in self.layers:
                h = layer(h, mask)
            return self.out(h) * mask

    class MSTCN(nn.Module):  # type: ignore[misc,name-defined]
        def __init__(self) -> None:
            super().__init__()
            f, layers, drop = int(arch["channels"]), int(arch["layers"]), float(arch.get("dropout", 0.5))
            dual = bool(arch.get("dual", False))
            self.stages = nn.ModuleList([Stage(n_inputs if s == 0 else n_classes, f, n_classes, layers, drop,
                                               dual=dual and s == 0) for s in range(int(arch["stages"]))])

        def forward(self, x: Any, lengths: Any) -> list[Any]:
            """``x``: (B, T, D), zero-padded after ``lengths`` → list of (B, T, C) logits, one per stage.

            Activations past a sequence's length are zeroed after every layer,
            so a padded sequence sees the zero padding of a lone one.
            """
            h = x.transpose(1, 2)
            mask = (torch.arange(x.shape[1])[None, :] < lengths[:, None]).to(x.dtype)[:, None, :]
            outs: list[Any] = []
            for k, stage in enumerate(self.stages):
                outs.append(stage(h if k == 0 else torch.softmax(outs[-1], dim=1) * mask, mask))
            return [o.transpose(1, 2) for o in outs]

    class BiGRU(nn.Module):  # type: ignore[misc,name-defined]
        def __init__(self) -> None:
            super().__init__()
            hid, layers, drop = int(arch["hidden"]), int(arch["layers"]), float(arch.get("dropout", 0.5))
            self.gru = nn.GRU(n_inputs, hid, num_layers=layers, batch_first=True, bidirectional=True,
                              dropout=drop if layers > 1 else 0.0)
            self.drop = nn.Dropout(drop)
            self.fc = nn.Linear(2 * hid, n_classes)

        def forward(self, x: Any, lengths: Any) -> list[Any]:
            pack = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
            h, _ = self.gru(pack)
            h, _ = nn.utils.rnn.pad_packed_sequence(h, batch_first=True, total_length=x.shape[1])
            return [self.fc(self.drop(h))]

    if arch["name"] == "mstcn":
        return MSTCN()
    if arch["name"] == "bigru":
        return BiGRU()
    raise UsageError(f"arch: expected one of mstcn, bigru, got {arch['name']!r}", param="arch")


def weights_of(module: Any) -> dict[str, np.ndarray]:
    """The module's parameters as float32 numpy arrays, by ``state_dict`` name."""
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in module.state_dict().items()}


def class_weights(labels: Sequence[np.ndarray], n_classes: int, power: float) -> np.ndarray:
    """Cross-entropy weights ``(N / (C n_c))^power`` of the ``C`` classes, scaled to a mean of 1.

    ``n_c`` is the number of labelled steps of class ``c`` in ``labels`` (codes, -1
    unlabelled) plus one, so a class without a step gets a finite weight; ``N`` is
    their sum. ``power`` 0.5 weighs a class 4 times rarer twice as much.

    Returns
    -------
    ndarray, shape (n_classes,)
    """
    y = np.concatenate([np.asarray(v) for v in labels]) if labels else np.zeros(0, np.int64)
    counts = np.bincount(y[y >= 0], minlength=n_classes)[:n_classes].astype(np.float64) + 1.0
    w = (counts.sum() / (n_classes * counts)) ** power
    return w / w.mean()


def _loss(torch: Any, outs: Sequence[Any], y: Any, smooth: float, weight: Any = None) -> Any:
    ce = torch.nn.functional.cross_entropy
    total = 0.0
    for o in outs:
        c = o.shape[-1]
        total = total + ce(o.reshape(-1, c), y.reshape(-1), weight=weight, ignore_index=-1)
        if smooth > 0 and o.shape[1] > 1:
            lp = torch.log_softmax(o, dim=-1)
            d = (lp[:, 1:] - lp[:, :-1].detach()) ** 2
            mask = ((y[:, 1:] >= 0) & (y[:, :-1] >= 0)).unsqueeze(-1)
            d = torch.clamp(d, max=_TAU2) * mask
            total = total + smooth * d.sum() / (mask.sum() * c).clamp(min=1)
    return total


def _pad(torch: Any, seqs: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[Any, Any, Any]:
    """Zero-padded (B, T, D) features, (B, T) labels padded with -1, and (B,) lengths."""
    t = max(len(x) for x, _ in seqs)
    x = np.zeros((len(seqs), t, seqs[0][0].shape[1]), dtype=np.float32)
    y = np.full((len(seqs), t), -1, dtype=np.int64)
    for i, (xi, yi) in enumerate(seqs):
        x[i, :len(xi)] = xi
        y[i, :len(yi)] = yi
    return torch.from_numpy(x), torch.from_numpy(y), torch.tensor([len(xi) for xi, _ in seqs])


def _epoch(torch: Any, model: Any, opt: Any, train: Sequence[tuple[np.ndarray, np.ndarray]],
           groups: Sequence[Sequence[int]], order: np.ndarray, smooth: float, weight: Any = None) -> float:
    """One pass over ``train`` in ``order``, one optimiser step per group; the mean loss."""
    model.train()
    losses = []
    for g in groups:
        x, y, lengths = _pad(torch, [train[i] for i in order[list(g)]])
        opt.zero_grad()
        loss = _loss(torch, model(x, lengths), y, smooth, weight)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return float(np.mean(losses))


def fit(train: Sequence[tuple[np.ndarray, np.ndarray]], arch: Mapping[str, Any], n_classes: int, *,
        epochs: int, lr: float, smooth: float, seed: int, batch: int = 4,
        validate: Callable[[dict[str, np.ndarray]], float] | None = None, every: int = 5,
        patience: int | None = None, on_epoch: Callable[[int, float, float | None], None] | None = None,
        threads: int | None = None, schedule: str = "constant", class_weight: float = 0.0
        ) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
    """Train a network on whole sequences, ``batch`` per optimiser step, in a seeded order.

    Parameters
    ----------
    train : sequence of (ndarray (T, D) float32, ndarray (T,) int64)
        Normalised features at the model's rate and class codes (-1: unlabelled).
    arch : mapping
        Architecture (see :mod:`surgcli.segmentation.net`).
    n_classes : int
    epochs : int
        Maximum number of passes over ``train``.
    lr : float
        Adam learning rate (the initial one with a schedule).
    smooth : float
        Weight λ of the smoothing loss (0: none).
    seed : int
        Seeds the initial weights, dropout and the order of sequences.
    batch : int
        Sequences per optimiser step (zero-padded to the longest).
    validate : callable, optional
        Scores weights (higher is better); called every ``every`` epochs and
        the best weights are returned (early stopping).
    patience : int, optional
        Stop after this many validations without improvement.
    on_epoch : callable, optional
        ``on_epoch(epoch, mean_loss, validation_score_or_None)``.
    threads : int, optional
        torch intra-op threads.
    schedule : {"constant", "cosine"}
        Learning rate per epoch: constant, or cosine decay from ``lr`` to 0 over ``epochs``.
    class_weight : float
        Exponent ``p`` of the cross entropy's class weights (see :func:`class_weights`); 0: unweighted.

    Returns
    -------
    weights : dict of str to ndarray
    history : list of dict
        ``{"epoch", "loss"[, "val"]}`` per epoch.
    """
    torch = require_torch()
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    rng = np.random.default_rng(seed)
    model = build(arch, train[0][0].shape[1], n_classes)
    weight = None
    if class_weight:
        weight = torch.from_numpy(class_weights([y for _, y in train], n_classes, class_weight).astype(np.float32))
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    groups = [list(g) for g in np.array_split(np.arange(len(train)), max(1, -(-len(train) // batch)))]
    best: tuple[float, int, dict[str, np.ndarray]] | None = None
    history: list[dict[str, Any]] = []
    stale = 0
    for epoch in range(1, epochs + 1):
        if schedule == "cosine":
            for g in opt.param_groups:
                g["lr"] = lr * 0.5 * (1.0 + np.cos(np.pi * (epoch - 1) / epochs))
        rec: dict[str, Any] = {"epoch": epoch,
                               "loss": _epoch(torch, model, opt, train, groups, rng.permutation(len(train)), smooth,
                                              weight)}
        if validate is not None and (epoch % every == 0 or epoch == epochs):
            model.eval()
            w = weights_of(model)
            rec["val"] = float(validate(w))
            if best is None or rec["val"] > best[0]:
                best, stale = (rec["val"], epoch, w), 0
            else:
                stale += 1
        history.append(rec)
        if on_epoch is not None:
            on_epoch(epoch, rec["loss"], rec.get("val"))
        if patience is not None and stale >= patience:
            break
    model.eval()
    if best is not None:
        history.append({"best_epoch": best[1], "best_val": best[0]})
        return best[2], history
    return weights_of(model), history
