"""Training a gesture segmenter from labelled demonstrations (``surg train-segmenter``).

Labels come from the demonstrations table's ``gesture`` column or from a
segments table (``demo, label, start, stop``), optionally patched with a
versioned list of labelling corrections (:mod:`surgcli.segmentation.corrections`).
Each demo is used from its first to its last labelled frame (the JIGSAWS
release's gesture-recognition convention); unlabelled frames inside that range
are left out of the loss. Normalisation (mean and standard deviation of each
feature) is learned on the training demos only and stored in the model.
Early stopping scores a validation subset of the *training* users (never the
test fold) every few epochs and keeps the best weights.
"""

from __future__ import annotations

import functools
import hashlib
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from surgcli.errors import DataError, UsageError
from surgcli.evaluation.segments import runs, score_demo
from surgcli.parallel import Execution, map_items, resolve_jobs, resolve_scheduler
from surgcli.segmentation import decode as dec
from surgcli.segmentation import features as feat
from surgcli.segmentation import train as tr
from surgcli.segmentation.common import demo_slices
from surgcli.segmentation.model import FORMAT, FORMAT_VERSION, SegmenterModel, file_version
from surgcli.segmentation.splits import demo_groups

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: Metrics averaged into the early-stopping score.
VAL_METRICS = ("accuracy", "edit", "f1@10", "f1@25", "f1@50")


@dataclass(frozen=True)
class TrainParams:
    """Training settings of ``surg train-segmenter`` (defaults chosen by LOUO on Suturing; docs/segmentation.md).

    Attributes
    ----------
    features : str
        Feature set, a key of :data:`surgcli.segmentation.features.FEATURE_SETS`.
    arch : str
        ``mstcn`` or ``bigru``.
    rate_hz : float
        Internal rate of the network (Hz); the table is averaged down to it.
    stages, layers, channels : int
        MS-TCN size.
    hidden : int
        BiGRU units per direction (``layers`` layers).
    dropout : float
    epochs : int
        Maximum epochs.
    lr : float
        Adam learning rate.
    smooth : float
        Weight of the smoothing loss.
    batch : int
        Sequences per optimiser step.
    every : int
        Validate every this many epochs.
    patience : int
        Stop after this many validations without improvement.
    seed : int
    threads : int
        torch threads.
    schedule : str
        ``constant`` or ``cosine`` (the rate decays from ``lr`` to 0 over ``epochs``).
    dual : bool
        MS-TCN++'s dual dilated layers in the first stage.
    class_weight : float
        Exponent ``p`` of the loss's class weights ``(N / (C n_c))^p`` (``n_c`` the
        training steps of class ``c``): rarer gestures weigh more; 0 is plain
        cross entropy.
    refit : bool
        After early stopping, train again from the start on all the given
        demos (the validation demos too) for the best epoch's number of epochs,
        and keep those weights (early stopping picks the length of training).
    members : int
        Networks in the model (an ensemble): member ``i`` is trained from seed
        ``seed + i`` (with its own validation user, see :func:`train_model`)
        and the model's probabilities are the mean of theirs. More than one
        needs ``refit``, so that every member is trained on the same demos and
        shares one normalisation and class list.
    decoder : str
        How the model turns probabilities into labels: ``argmax`` (each step its
        most probable class) or ``viterbi`` (the most probable path under the
        gesture transitions counted on the training labels; see
        :mod:`surgcli.segmentation.decode`). Stored in the model.
    """

    features: str = "psm"
    arch: str = "mstcn"
    rate_hz: float = 5.0
    stages: int = 3
    layers: int = 8
    channels: int = 32
    hidden: int = 64
    dropout: float = 0.3
    epochs: int = 40
    lr: float = 2e-3
    smooth: float = 0.15
    batch: int = 4
    every: int = 5
    patience: int = 4
    seed: int = 0
    threads: int = 1
    schedule: str = "constant"
    dual: bool = False
    class_weight: float = 0.0
    refit: bool = True
    members: int = 3
    decoder: str = "viterbi"

    def __post_init__(self) -> None:
        if self.features not in feat.FEATURE_SETS:
            raise UsageError(f"features: expected one of {', '.join(feat.FEATURE_SETS)}, got {self.features!r}",
                             param="features")
        if self.arch not in ("mstcn", "bigru"):
            raise UsageError(f"arch: expected mstcn or bigru, got {self.arch!r}", param="arch")
        for name in ("stages", "layers", "channels", "hidden", "epochs", "batch", "every", "patience", "threads",
                     "members"):
            if int(getattr(self, name)) < 1:
                raise UsageError(f"{name}: expected >= 1, got {getattr(self, name)}", param=name)
        for name in ("rate_hz", "lr"):
            if not getattr(self, name) > 0:
                raise UsageError(f"{name}: expected > 0, got {getattr(self, name)}", param=name)
        if self.decoder not in dec.METHODS:
            raise UsageError(f"decoder: expected one of {', '.join(dec.METHODS)}, got {self.decoder!r}",
                             param="decoder")
        if self.schedule not in ("constant", "cosine"):
            raise UsageError(f"schedule: expected constant or cosine, got {self.schedule!r}", param="schedule")
        if not 0 <= self.class_weight <= 2:
            raise UsageError(f"class_weight: expected a value in [0, 2], got {self.class_weight}",
                             param="class_weight")
        if self.members > 16:
            raise UsageError(f"members: expected at most 16 networks, got {self.members}", param="members")
        if self.members > 1 and not self.refit:
            raise UsageError("members: an ensemble needs the refit (every network trained on all the demos, so they "
                             "share one normalisation and class list); keep the refit on or train one member",
                             param="members")
        if not 0 <= self.dropout < 1:
            raise UsageError(f"dropout: expected a value in [0, 1), got {self.dropout}", param="dropout")

    def arch_dict(self) -> dict[str, Any]:
        if self.arch == "mstcn":
            return {"name": "mstcn", "stages": self.stages, "layers": self.layers, "channels": self.channels,
                    "dropout": self.dropout, **({"dual": True} if self.dual else {})}
        return {"name": "bigru", "layers": self.layers, "hidden": self.hidden, "dropout": self.dropout}


@dataclass
class LabelledDemo:
    """One demo cropped to its labelled range: features, labels and where the crop lies.

    Attributes
    ----------
    x : ndarray (n, D) float32
        Unnormalised features.
    labels : ndarray (n,) object
        Gesture label per frame, ``None`` where unlabelled.
    offset : int
        Row of the demo where the crop starts.
    rate_hz : float
    """

    x: np.ndarray
    labels: np.ndarray
    offset: int
    rate_hz: float
    extra: dict[str, Any] = field(default_factory=dict)


def demo_labels(df_demo: pd.DataFrame, segments: Sequence[tuple[int, int, str]] | None) -> np.ndarray:
    """Per-row labels of one demo: from ``segments`` (frame ranges) if given, else its ``gesture`` column."""
    n = len(df_demo)
    if segments is None:
        if "gesture" not in df_demo.columns:
            return np.full(n, None, dtype=object)
        g = df_demo["gesture"].to_numpy(dtype=object)
        return np.array([None if (v is None or (isinstance(v, float) and np.isnan(v))) else str(v) for v in g],
                        dtype=object)
    frame = df_demo["frame"].to_numpy(np.int64)
    out = np.full(n, None, dtype=object)
    for s, e, lab in segments:
        out[(frame >= s) & (frame < e)] = lab
    return out


def labelled_demos(demos_df: pd.DataFrame, arms: Sequence[str],
                   segments: Mapping[str, Sequence[tuple[int, int, str]]] | None = None,
                   corrections: Any = None, only: Sequence[str] | None = None) -> dict[str, LabelledDemo]:
    """Features and labels of every demo with at least one labelled frame, cropped to the labelled range.

    Parameters
    ----------
    demos_df : DataFrame
        Demonstrations table.
    arms : sequence of str
    segments : mapping demo → list of (start, stop, label), optional
        Labels from a segments table instead of the ``gesture`` column.
    corrections : Corrections, optional
        Applied to the labels before cropping.
    only : sequence of str, optional
        Demos to read (default all).
    """
    feat.check_columns(list(demos_df.columns), arms)
    out: dict[str, LabelledDemo] = {}
    keep = set(only) if only is not None else None
    for demo, a, b in demo_slices(demos_df):
        if keep is not None and demo not in keep:
            continue
        df = demos_df.iloc[a:b]
        segs = None if segments is None else segments.get(demo, [])
        lab = demo_labels(df, segs)
        if corrections is not None:
            lab = corrections.apply(demo, lab, df["frame"].to_numpy(np.int64))
        has = np.flatnonzero(lab != None)  # noqa: E711 (elementwise over objects)
        if len(has) == 0:
            continue
        s, e = int(has[0]), int(has[-1]) + 1
        out[demo] = LabelledDemo(x=feat.demo_features(df.iloc[s:e], arms), labels=lab[s:e], offset=s,
                                 rate_hz=feat.table_rate(df["t"].to_numpy(float), 30.0))
    return out


def data_hash(data: Mapping[str, LabelledDemo]) -> str:
    """SHA-256 of the training demos' names, features and labels (in name order)."""
    h = hashlib.sha256()
    for d in sorted(data):
        h.update(d.encode() + b"\0")
        h.update(np.ascontiguousarray(data[d].x, np.float32).tobytes())
        h.update("\0".join("" if v is None else str(v) for v in data[d].labels).encode())
    return h.hexdigest()


def class_order(labels: Sequence[str]) -> list[str]:
    """Classes sorted naturally (``G1, G2, … G10``)."""
    def key(s: str) -> tuple[str, int, str]:
        head = s.rstrip("0123456789")
        tail = s[len(head):]
        return (head, int(tail) if tail else -1, s)
    return sorted(set(labels), key=key)


def choose_validation(demos: Sequence[str], info: Mapping[str, Mapping[str, Any]] | None, seed: int,
                      exclude_group: str | None = None) -> list[str]:
    """Demos of one training user for early stopping (picked by ``seed``); every 5th demo without user info."""
    groups = demo_groups(demos, info, "louo")
    names = sorted({g for g in groups.values() if g != exclude_group})
    if len(names) >= 2:
        pick = names[seed % len(names)]
        return [d for d in demos if groups.get(d) == pick]
    ordered = sorted(demos)
    return ordered[4::5] if len(ordered) >= 5 else []


def _codes(labels: np.ndarray, classes: Sequence[str]) -> np.ndarray:
    idx = {c: i for i, c in enumerate(classes)}
    return np.array([idx.get(v, -1) if v is not None else -1 for v in labels], dtype=np.int64)


def score_predictions(model: SegmenterModel, data: Mapping[str, LabelledDemo]
                      ) -> list[tuple[str, dict, Any, np.ndarray]]:
    """``(demo, scores, counts, predicted codes)`` of each demo: the model's labels against the demo's."""
    out = []
    classes = np.array(model.classes + [None], dtype=object)
    for d in sorted(data):
        ld = data[d]
        pred = model.labels(ld.x, ld.rate_hz)[1]
        s, c = score_demo(runs(classes[pred]), runs(ld.labels))
        out.append((d, s, c, pred))
    return out


@dataclass(frozen=True)
class NetworkJob:
    """One network of a model to train (a member of an ensemble, or the only one).

    Attributes
    ----------
    params : TrainParams
        The model's settings with this network's seed (``members`` 1).
    validation : tuple of str
        Its early-stopping demos.
    stage : str
        Its name in progress reports: ``""`` or ``"member 2/3"``.
    """

    params: TrainParams
    validation: tuple[str, ...]
    stage: str = ""


def network_jobs(params: TrainParams, validation: Sequence[str] | Callable[[int], Sequence[str]] = ()
                 ) -> list[NetworkJob]:
    """The networks of a model: member ``i`` from seed ``seed + i``, with its validation demos."""
    out = []
    for i in range(params.members):
        seed = params.seed + i
        val = validation(seed) if callable(validation) else validation
        out.append(NetworkJob(replace(params, seed=seed, members=1), tuple(val),
                              f"member {i + 1}/{params.members}" if params.members > 1 else ""))
    return out


def runs_in_parallel(execution: Execution | None, n_jobs: int) -> bool:
    """Whether ``execution`` sends ``n_jobs`` networks to worker processes (or a scheduler)."""
    if execution is None or n_jobs < 2:
        return False
    return resolve_jobs(execution.jobs) > 1 or resolve_scheduler(execution.scheduler) is not None


def train_model(data: Mapping[str, LabelledDemo], params: TrainParams | None = None,
                validation: Sequence[str] | Callable[[int], Sequence[str]] = (),
                on_epoch: Callable[[int, float, float | None, str], None] | None = None,
                extra: Mapping[str, Any] | None = None, execution: Execution | None = None) -> SegmenterModel:
    """Train a segmenter on ``data`` minus ``validation`` (which steers early stopping), then refit.

    With ``params.refit`` (the default) and validation demos, the best epoch of
    that run is how long a second run trains, from the same seed, on all of
    ``data``; its weights are the model's. Normalisation and classes then come
    from all of ``data``. With ``params.members`` > 1 this is done once per
    member, from seeds ``seed``, ``seed + 1`` …, and the model holds them all.

    Parameters
    ----------
    data : mapping demo → LabelledDemo
    params : TrainParams
    validation : sequence of str, or callable seed → sequence of str
        Demos of ``data`` held out for early stopping (a callable gives each
        member's from its seed); empty: train ``epochs`` epochs.
    on_epoch : callable, optional
        ``on_epoch(epoch, loss, validation score or None, stage)``; ``stage`` names
        the run: ``""`` (the early-stopped run of a single network), ``"refit"``,
        ``"member 2/3"``, ``"member 2/3 refit"``. Not called when the members
        train in worker processes.
    extra : mapping, optional
        Merged into the header's ``training`` record.
    execution : Execution, optional
        With ``jobs`` > 1 the members train in that many worker processes
        (``execution.progress`` counts finished networks); each network is the
        same, bit for bit, as when trained here.

    Raises
    ------
    DataError
        No labelled training demo.
    """
    p = params or TrainParams()
    t0 = time.monotonic()
    jobs = network_jobs(p, validation)
    if runs_in_parallel(execution, len(jobs)):
        runs_ = list(map_items(functools.partial(train_network, data), jobs, execution,
                               describe=lambda j: j.stage or "network"))
    else:
        runs_ = [train_network(data, j, on_epoch) for j in jobs]
    return assemble_model(data, p, runs_, seconds=time.monotonic() - t0, extra=extra)


def assemble_model(data: Mapping[str, LabelledDemo], params: TrainParams,
                   runs: Sequence[tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]],
                   seconds: float, extra: Mapping[str, Any] | None = None) -> SegmenterModel:
    """One model from its trained networks (:func:`train_network` results, in member order)."""
    p = params
    header, _, first = runs[0]
    header = dict(header)
    for h, _, _ in runs[1:]:  # the refit makes every member's demos, normalisation and classes the same
        assert h["normalisation"] == header["normalisation"] and h["classes"] == header["classes"]
    record = {k: v for k, v in first.items() if k not in ("demos", "seconds")}
    final_names = first["demos"]
    header["training"] = {
        "demos": final_names, **record,
        "data_sha256": data_hash({d: data[d] for d in final_names}),
        "epochs": p.epochs, "params": {k: getattr(p, k) for k in TrainParams.__dataclass_fields__},
        "seconds": round(seconds, 1), **(extra or {}),
    }
    if p.decoder != "argmax":
        header["decoder"] = {"method": p.decoder, **transition_model(data, final_names, header)}
    header["version"] = file_version(p.members, p.decoder != "argmax")
    if header["version"] > 1:
        header["members"] = p.members
    if p.members > 1:
        header["training"]["members"] = [{k: v for k, v in r.items() if k not in ("demos", "refit")}
                                         for _, _, r in runs]
    return SegmenterModel(header=header, networks=[w for _, w, _ in runs])


def transition_model(data: Mapping[str, LabelledDemo], names: Sequence[str], header: dict[str, Any]
                     ) -> dict[str, list]:
    """The decoder's ``log_initial`` and ``log_transitions`` from the labels of ``names``.

    Each demo's labels are taken at the network's steps (the model ``header``'s
    classes and rate; the middle frame of each block, as in training) and
    counted by :func:`surgcli.segmentation.decode.transition_counts`.
    """
    model = SegmenterModel(header=header, networks=[{}])
    seqs = [feat.pool_labels(_codes(data[d].labels, header["classes"]), model.stride(data[d].rate_hz)) for d in names]
    first, trans = dec.transition_counts(seqs, len(header["classes"]))
    return {"log_initial": first.tolist(), "log_transitions": trans.tolist()}


def train_network(data: Mapping[str, LabelledDemo], job: NetworkJob,
                  on_epoch: Callable[[int, float, float | None, str], None] | None = None
                  ) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """One network: header (without ``training``), weights and its record (demos, seed, best epoch …)."""
    t0 = time.monotonic()
    header, weights, record = _train_network(data, job.params, job.validation, on_epoch, job.stage)
    record["seconds"] = round(time.monotonic() - t0, 1)
    return header, weights, record


def _train_network(data: Mapping[str, LabelledDemo], p: TrainParams, validation: Sequence[str],
                   on_epoch: Callable[[int, float, float | None, str], None] | None, stage: str = ""
                   ) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
    """One network: header (without ``training``), weights and its record (demos, seed, best epoch …)."""

    def report(name: str) -> Callable[[int, float, float | None], None] | None:
        if on_epoch is None:
            return None
        return lambda e, loss, v: on_epoch(e, loss, v, name)

    val = [d for d in validation if d in data]
    train_names = [d for d in sorted(data) if d not in set(val)]
    if not train_names:
        raise DataError("training set: no demo with labelled frames (gesture column or segments)")
    refit = p.refit and bool(val)
    final_names = sorted(data) if refit else train_names
    header = first = _header(p, data, train_names)
    val_data = {d: data[d] for d in val}

    def validate(w: dict[str, np.ndarray]) -> float:
        m = SegmenterModel(header=first, networks=[w])
        res = score_predictions(m, val_data)
        return float(np.mean([[r[1][k] for k in VAL_METRICS] for r in res]))

    fit = {"arch": first["arch"], "lr": p.lr, "smooth": p.smooth, "seed": p.seed, "batch": p.batch,
           "threads": p.threads, "schedule": p.schedule, "class_weight": p.class_weight}
    weights, history = tr.fit(_sequences(data, train_names, first), n_classes=len(first["classes"]),
                              epochs=p.epochs, validate=validate if val_data else None, every=p.every,
                              patience=p.patience, on_epoch=report(stage), **fit)
    best = next((h for h in history if "best_epoch" in h), None)
    best_epoch = best["best_epoch"] if best else p.epochs
    if refit:  # the validation demos join; normalisation and classes of all the demos
        header = _header(p, data, final_names)
        weights, _ = tr.fit(_sequences(data, final_names, header), n_classes=len(header["classes"]),
                            epochs=best_epoch, validate=None, on_epoch=report(f"{stage} refit".strip()), **fit)
    record = {"demos": final_names, "validation_demos": val, "refit": refit, "seed": p.seed,
              "epochs_run": max(h.get("epoch", 0) for h in history), "best_epoch": best_epoch,
              "validation_score": best["best_val"] if best else None}
    return header, weights, record


def _sequences(data: Mapping[str, LabelledDemo], names: Sequence[str], header: dict[str, Any]
               ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Normalised features pooled to the model's rate, and class codes, of the demos ``names``."""
    model = SegmenterModel(header=header, networks=[{}])
    out = []
    for d in names:
        s = model.stride(data[d].rate_hz)
        out.append((feat.pool(model.normalise(data[d].x), s),
                    feat.pool_labels(_codes(data[d].labels, header["classes"]), s)))
    return out


def _header(p: TrainParams, data: Mapping[str, LabelledDemo], names: Sequence[str]) -> dict[str, Any]:
    """The model header before training: architecture, features, the normalisation and classes of ``names``."""
    classes = class_order([v for d in names for v in data[d].labels if v is not None])
    arms = feat.FEATURE_SETS[p.features]
    x_all = np.concatenate([data[d].x for d in names]).astype(np.float64)
    mean, std = x_all.mean(axis=0), x_all.std(axis=0)
    std = np.where(std > 1e-9, std, 1.0)
    rates = sorted({round(data[d].rate_hz, 6) for d in names})
    return {
        "format": FORMAT, "version": FORMAT_VERSION, "arch": p.arch_dict(),
        "features": {"set": p.features, "arms": list(arms), "names": feat.feature_names(arms)},
        "normalisation": {"mean": [float(v) for v in mean], "std": [float(v) for v in std]},
        "classes": classes, "rate_hz": float(p.rate_hz), "input_rate_hz": float(rates[len(rates) // 2]),
    }
