"""Cross-validation of the learned segmenter over a splits table (``surg crossval``).

For each fold one model is trained on the fold's training demos (early
stopping on one of its training users) and predicts the fold's test demos,
each cropped to its labelled range. Scores follow both conventions of the
field (see :mod:`surgcli.evaluation.segments`):

``per_trial``
    every metric computed per test trial, then averaged (Lea et al.'s TCN
    code, colincsl/TemporalConvolutionalNetworks: the anchors of issue 21);
``pooled``
    frames and F1 counts pooled over trials, edit averaged over trials (the
    MS-TCN ``eval.py`` convention).

Each is given per fold, as mean ± sd over folds, and over all test trials at
once (``overall``). The confusion matrix pools all test frames (rows: ground
truth, columns: prediction).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from surgcli.errors import DataError
from surgcli.evaluation.segments import DemoCounts, pool, scores_from_counts
from surgcli.parallel import Execution, imap_items
from surgcli.segmentation.learn import (
    LabelledDemo,
    NetworkJob,
    TrainParams,
    assemble_model,
    choose_validation,
    class_order,
    network_jobs,
    runs_in_parallel,
    score_predictions,
    train_network,
)

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

METRICS = ("accuracy", "edit", "f1@10", "f1@25", "f1@50")


def _summaries(results: Sequence[tuple[str, dict, Any, np.ndarray]]) -> dict[str, dict[str, float]]:
    per_trial = {k: float(np.mean([r[1][k] for r in results])) for k in METRICS}
    pooled = scores_from_counts(pool([r[2] for r in results]))
    pooled_out = {k: float(pooled[k]) for k in METRICS}
    pooled_out["edit"] = per_trial["edit"]  # MS-TCN eval.py averages edit over videos
    return {"per_trial": per_trial, "pooled": pooled_out}


def _mean_sd(folds: Sequence[dict[str, Any]], conv: str) -> dict[str, dict[str, float]]:
    out = {}
    for k in METRICS:
        v = np.array([f["scores"][conv][k] for f in folds])
        out[k] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0}
    return out


def confusion(results: Sequence[tuple[str, dict, Any, np.ndarray]], data: Mapping[str, LabelledDemo],
              classes: Sequence[str]) -> np.ndarray:
    """Frame counts (gt class × predicted class) over the labelled frames of all test demos."""
    idx = {c: i for i, c in enumerate(classes)}
    m = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for demo, _, _, pred in results:
        gt = data[demo].labels
        ok = np.array([v is not None for v in gt])
        g = np.array([idx[v] for v in gt[ok]], dtype=np.int64)
        p = pred[ok]
        np.add.at(m, (g, p), 1)
    return m


def crossval(data: Mapping[str, LabelledDemo], splits: pd.DataFrame, params: TrainParams | None = None,
             folds: Sequence[int] | None = None, info: Mapping[str, Mapping[str, Any]] | None = None,
             on_fold: Callable[[int, dict[str, Any]], None] | None = None,
             on_epoch: Callable[[int, int, float, float | None, str], None] | None = None,
             execution: Execution | None = None) -> dict[str, Any]:
    """Train and test one model per fold.

    Parameters
    ----------
    data : mapping demo → LabelledDemo
        The labelled demos (:func:`surgcli.segmentation.learn.labelled_demos`).
    splits : DataFrame
        ``fold, role, demo`` (:mod:`surgcli.segmentation.splits`).
    params : TrainParams
    folds : sequence of int, optional
        Run only these folds.
    info : mapping, optional
        Per-demo metadata (users for the validation subset).
    on_fold : callable, optional
        ``on_fold(fold, fold_report)`` after each fold.
    on_epoch : callable, optional
        ``on_epoch(fold, epoch, loss, validation, stage)`` (``stage`` as for
        :func:`~surgcli.segmentation.learn.train_model`); not called in parallel.
    execution : Execution, optional
        With ``jobs`` > 1 every network of every fold (folds × members) is a
        task for that many worker processes; the scores are the same as in
        one process, and each fold's ``seconds`` is then the sum of its
        networks' training times.

    Returns
    -------
    dict
        ``folds`` (per fold: test/validation demos, best epoch, seconds,
        ``scores`` per convention, ``per_demo``), ``mean_sd``, ``overall``,
        ``confusion`` (``classes``, ``matrix``), ``seconds``.

    Raises
    ------
    DataError
        A fold whose training demos have no labelled frame, or no fold to run.
    """
    p = params or TrainParams()
    t0 = time.monotonic()
    fold_ids = sorted({int(f) for f in splits["fold"]})
    if folds is not None:
        fold_ids = [f for f in fold_ids if f in set(folds)]
    if not fold_ids:
        raise DataError("splits: no fold to run")
    plans = []
    for k in fold_ids:
        rows = splits[splits["fold"] == k]
        train = [d for d in rows.loc[rows["role"] == "train", "demo"].astype(str) if d in data]
        test = [d for d in rows.loc[rows["role"] == "test", "demo"].astype(str) if d in data]
        if not train:
            raise DataError(f"splits fold {k}: no training demo has labelled frames")
        if not test:
            continue
        group = str(rows["group"].iloc[0]) if "group" in rows.columns else None

        def val_of(seed: int, train: list[str] = train, k: int = k, group: str | None = group) -> list[str]:
            return choose_validation(train, info, seed + k, exclude_group=group)

        plans.append((k, group, train, test, network_jobs(p, val_of)))
    reports: list[dict[str, Any]] = []

    def finish(k: int, group: str | None, train: list[str], test: list[str],
               nets: Sequence[tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]], seconds: float) -> None:
        model = assemble_model({d: data[d] for d in train}, p, nets, seconds=seconds)
        record = model.header["training"]
        res = score_predictions(model, {d: data[d] for d in test})
        seen = {str(v) for d in test for v in data[d].labels if v is not None}
        classes = class_order(sorted(set(model.classes) | seen))
        remap = np.array([classes.index(c) for c in model.classes], dtype=np.int64)
        res = [(d, sc, c, remap[pred]) for d, sc, c, pred in res]
        rep = {"fold": k, "group": group, "test": test, "validation": record["validation_demos"],
               "best_epoch": record["best_epoch"], "validation_score": record["validation_score"],
               **({"members": record["members"]} if "members" in record else {}),
               "seconds": round(seconds, 1), "scores": _summaries(res),
               "confusion": {"classes": classes, "matrix": confusion(res, data, classes).tolist()},
               "per_demo": [{"demo": d, **{m: round(sc[m], 2) for m in METRICS}, "counts": _counts_dict(c)}
                            for d, sc, c, _ in res]}
        reports.append(rep)
        if on_fold is not None:
            on_fold(k, rep)

    if runs_in_parallel(execution, sum(len(jobs) for *_, jobs in plans)):
        tasks = [(train, job) for _, _, train, _, jobs in plans for job in jobs]
        stream = imap_items(functools.partial(_fold_network, data), tasks, execution,
                            describe=lambda t: t[1].stage or "network")
        for k, group, train, test, jobs in plans:
            nets = [next(stream) for _ in jobs]
            finish(k, group, train, test, nets, seconds=sum(r["seconds"] for _, _, r in nets))
    else:
        for k, group, train, test, jobs in plans:
            tf = time.monotonic()
            fold_epoch: Callable[[int, float, float | None, str], None] | None = None
            if on_epoch is not None:
                def fold_epoch(e: int, loss: float, v: float | None, stage: str, k: int = k) -> None:
                    on_epoch(k, e, loss, v, stage)
            sub = {d: data[d] for d in train}
            nets = [train_network(sub, job, fold_epoch) for job in jobs]
            finish(k, group, train, test, nets, seconds=time.monotonic() - tf)
    if not reports:
        raise DataError("splits: no fold has a labelled test demo")
    return {**merge_folds(reports), "seconds": round(time.monotonic() - t0, 1)}


def _fold_network(data: Mapping[str, LabelledDemo], task: tuple[list[str], NetworkJob]
                  ) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """One network of one fold (a worker task): trained on the fold's training demos."""
    train, job = task
    return train_network({d: data[d] for d in train}, job)


def _counts_dict(c: DemoCounts) -> dict[str, Any]:
    d = asdict(c)
    d["overlaps"] = {str(t): list(v) for t, v in (c.overlaps or {}).items()}
    return d


def _counts_of(d: dict[str, Any]) -> DemoCounts:
    c = DemoCounts(**{k: v for k, v in d.items() if k != "overlaps"})
    c.overlaps = {float(t): (int(v[0]), int(v[1]), int(v[2])) for t, v in d["overlaps"].items()}
    return c


def merge_folds(folds: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """``folds``, ``mean_sd``, ``overall`` and ``confusion`` from fold reports (of one run or of several
    runs of single folds: ``surg crossval --fold k`` in parallel, then merged)."""
    folds = sorted(folds, key=lambda f: f["fold"])
    results = [(r["demo"], {m: r[m] for m in METRICS}, _counts_of(r["counts"]), None)
               for f in folds for r in f["per_demo"]]
    per_trial = {k: float(np.mean([r[1][k] for r in results])) for k in METRICS}
    pooled = scores_from_counts(pool([r[2] for r in results]))
    overall = {"per_trial": per_trial, "pooled": {**{k: float(pooled[k]) for k in METRICS},
                                                  "edit": per_trial["edit"]}}
    order = class_order(sorted({str(c) for f in folds for c in f["confusion"]["classes"]}))
    total = np.zeros((len(order), len(order)), dtype=np.int64)
    for f in folds:
        idx = [order.index(c) for c in f["confusion"]["classes"]]
        total[np.ix_(idx, idx)] += np.asarray(f["confusion"]["matrix"], dtype=np.int64)
    return {"folds": list(folds), "mean_sd": {conv: _mean_sd(folds, conv) for conv in ("per_trial", "pooled")},
            "overall": overall, "trials": len(results),
            "confusion": {"classes": order, "matrix": total.tolist(), "rows": "ground truth",
                          "columns": "prediction"}}
