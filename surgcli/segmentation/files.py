"""File-level drivers of the learned segmenter: ``surg splits``, ``train-segmenter``, ``crossval``.

Each reads tables, calls the library (:mod:`~surgcli.segmentation.splits`,
:mod:`~surgcli.segmentation.learn`, :mod:`~surgcli.segmentation.crossval`)
and writes its output atomically.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from surgcli.errors import DataError, UsageError
from surgcli.io import atomic_output, is_stdio
from surgcli.parallel import Execution
from surgcli.segmentation import features as feat
from surgcli.segmentation import splits as sp
from surgcli.segmentation.corrections import load_corrections
from surgcli.segmentation.crossval import crossval, merge_folds
from surgcli.segmentation.learn import LabelledDemo, TrainParams, choose_validation, labelled_demos, train_model
from surgcli.segmentation.model import SegmenterModel
from surgcli.tables import read_table

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

_TASK = re.compile(r"^(?P<task>.+)_[A-Z]\d{3}$")


def _demo_info(meta: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {str(k): (v or {}) for k, v in (meta.get("demos") or {}).items()}


def read_splits(path: str | os.PathLike[str]) -> pd.DataFrame:
    """A splits table from ``.parquet`` or ``.csv``."""
    import pandas as pd
    import pyarrow as pa

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: no such splits file")
    try:
        df = pd.read_csv(p) if p.suffix.lower() == ".csv" else pd.read_parquet(p)
    except (OSError, ValueError, pa.ArrowException, pd.errors.ParserError) as exc:
        raise DataError(f"{p}: not a readable splits table ({type(exc).__name__})") from None
    sp.check_splits(df, p)
    return df


def splits_file(demos: str | os.PathLike[str], output: str | os.PathLike[str], *, protocol: str = "louo",
                release: str | os.PathLike[str] | None = None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """``surg splits``: the folds of a demonstrations table, written as Parquet (or CSV by suffix / stdout).

    Parameters
    ----------
    demos : path
        Demonstrations table.
    output : path or "-"
        ``.parquet`` (hash in the metadata) or ``.csv``; ``-`` writes CSV to stdout.
    protocol : {"louo", "loso"}
    release : path, optional
        A JIGSAWS folder with ``Experimental_setup/``: the generated folds are
        compared with the release's for each task of the table.

    Returns
    -------
    splits : DataFrame
    report : dict
        ``hash``, ``folds``, ``ungrouped`` demos and, with ``release``, per task
        the :func:`surgcli.segmentation.splits.compare_release` result.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    tab = read_table(demos, kind="demonstrations")
    names = list(dict.fromkeys(tab.df["demo"].astype(str)))
    df, ungrouped = sp.make_splits(names, protocol, _demo_info(tab.meta))
    h = sp.splits_hash(df)
    report: dict[str, Any] = {"protocol": protocol, "hash": h, "folds": int(df["fold"].nunique()),
                              "demos": len(names), "ungrouped": ungrouped}
    if release is not None:
        tasks = sorted({m["task"] for d in names if (m := _TASK.match(d))})
        report["release"] = {t: sp.compare_release(df[df["demo"].str.startswith(t + "_")],
                                                   sp.release_folds(Path(release), t, protocol)) for t in tasks}
    if is_stdio(output):
        import sys

        sys.stdout.write(df.to_csv(index=False))
        return df, report
    with atomic_output(output) as tmp:
        if str(output).lower().endswith(".csv"):
            df.to_csv(tmp, index=False)
        else:
            t = pa.Table.from_pandas(df, preserve_index=False)
            meta = {"kind": "splits", "protocol": protocol, "hash": h, "source": str(demos)}
            t = t.replace_schema_metadata({b"surgcli": json.dumps(meta).encode()})
            pq.write_table(t, tmp)
    return df, report


def _segments_by_demo(path: str | os.PathLike[str]) -> dict[str, list[tuple[int, int, str]]]:
    seg = read_table(path, kind="segments").df
    if "arm" in seg.columns and seg["arm"].notna().any() and seg["arm"].nunique() > 1:
        raise DataError(f"{path}: segments of several arms; labels need one segmentation per demo")
    out: dict[str, list[tuple[int, int, str]]] = {}
    for d, s, e, lab in zip(seg["demo"].astype(str), seg["start"], seg["stop"], seg["label"].astype(str),
                            strict=True):
        out.setdefault(d, []).append((int(s), int(e), lab))
    return out


def load_labelled(demos: str | os.PathLike[str], params: TrainParams, segments: str | os.PathLike[str] | None,
                  corrections: str | None, only: Sequence[str] | None = None
                  ) -> tuple[dict[str, LabelledDemo], dict[str, dict[str, Any]], dict[str, Any]]:
    """Labelled demos of a table, their metadata and a record of where the labels came from."""
    tab = read_table(demos, kind="demonstrations")
    arms = feat.FEATURE_SETS[params.features]
    feat.check_columns(list(tab.df.columns), arms, str(demos))
    segs = _segments_by_demo(segments) if segments is not None else None
    corr = load_corrections(corrections) if corrections else None
    data = labelled_demos(tab.df, arms, segments=segs, corrections=corr, only=only)
    labels = {"labels": f"segments table {segments}" if segments is not None else "gesture column",
              "corrections": corr.describe() if corr else None}
    return data, _demo_info(tab.meta), labels


def train_segmenter_file(demos: str | os.PathLike[str], output: str | os.PathLike[str],
                         *, segments: str | os.PathLike[str] | None = None,
                         splits: str | os.PathLike[str] | None = None, fold: int | None = None,
                         corrections: str | None = None, params: TrainParams | None = None,
                         card: dict[str, Any] | None = None,
                         on_epoch: Callable[[int, float, float | None, str], None] | None = None,
                         execution: Execution | None = None) -> SegmenterModel:
    """``surg train-segmenter``: train on a table (or one fold's training demos) and write the model.

    Raises
    ------
    UsageError
        ``fold`` without ``splits`` or the other way round, or a fold the splits lack.
    DataError
        No labelled training demo, or the table lacks the features' columns.
    """
    p = params or TrainParams()
    only = None
    group = None
    if (splits is None) != (fold is None):
        raise UsageError("splits and fold: give both or neither", param="fold" if fold is None else "splits")
    if splits is not None:
        s = read_splits(splits)
        rows = s[s["fold"] == fold]
        if rows.empty:
            raise UsageError(f"fold: expected one of {', '.join(map(str, sorted(s['fold'].unique())))}, got {fold}",
                             param="fold")
        only = list(rows.loc[rows["role"] == "train", "demo"].astype(str))
        group = str(rows["group"].iloc[0]) if "group" in rows.columns else None
    data, info, labels = load_labelled(demos, p, segments, corrections, only)
    if not data:
        where = f"fold {fold} of {splits}" if splits is not None else str(demos)
        raise DataError(f"{where}: no training demo has labelled frames (gesture column or segments)")
    names = sorted(data)
    extra = {**labels, "source": str(demos), "splits": str(splits) if splits else None, "fold": fold}
    model = train_model(data, p, validation=lambda seed: choose_validation(names, info, seed, exclude_group=group),
                        on_epoch=on_epoch, extra=extra, execution=execution)
    if card:
        model.header["card"] = card
    model.save(output)
    return model


def crossval_file(demos: str | os.PathLike[str], splits: str | os.PathLike[str], output: str | os.PathLike[str],
                  *, segments: str | os.PathLike[str] | None = None, corrections: str | None = None,
                  params: TrainParams | None = None, folds: Sequence[int] | None = None,
                  on_fold: Callable[[int, dict[str, Any]], None] | None = None,
                  on_epoch: Callable[[int, int, float, float | None, str], None] | None = None,
                  execution: Execution | None = None) -> dict[str, Any]:
    """``surg crossval``: one model per fold, scores of its test fold, a JSON report."""
    p = params or TrainParams()
    s = read_splits(splits)
    data, info, labels = load_labelled(demos, p, segments, corrections)
    rep = crossval(data, s, p, folds=folds, info=info, on_fold=on_fold, on_epoch=on_epoch, execution=execution)
    report = {"demonstrations": str(demos), "splits": str(splits), "splits_hash": sp.splits_hash(s),
              **labels, "corrections_used": labels["corrections"]["name"] if labels["corrections"] else
              "none (release labels as-is)",
              "params": {k: getattr(p, k) for k in TrainParams.__dataclass_fields__}, **rep}
    text = json.dumps(report, indent=1) + "\n"
    if is_stdio(output):
        import sys

        sys.stdout.write(text)
    else:
        with atomic_output(output, binary=False) as tmp:
            Path(tmp).write_text(text)
    return report


def merge_crossval_files(reports: Sequence[str | os.PathLike[str]], output: str | os.PathLike[str]) -> dict[str, Any]:
    """Merge the reports of ``surg crossval --fold k`` runs (same table, splits and settings) into one."""
    docs = []
    for r in reports:
        try:
            docs.append(json.loads(Path(r).read_text()))
        except (OSError, ValueError) as exc:
            raise DataError(f"{r}: not a readable crossval report ({type(exc).__name__})") from None
    keys = ("demonstrations", "splits_hash", "corrections_used", "params")
    for d, r in zip(docs[1:], reports[1:], strict=True):
        for k in keys:
            if d.get(k) != docs[0].get(k):
                raise DataError(f"{r}: {k} differs from {reports[0]}'s; only runs of one setting merge")
    folds = [f for d in docs for f in d["folds"]]
    if len({f["fold"] for f in folds}) != len(folds):
        raise DataError("reports: a fold appears in more than one report")
    merged = {**{k: docs[0].get(k) for k in docs[0] if k not in ("folds", "mean_sd", "overall", "confusion",
                                                                   "trials", "seconds")},
              **merge_folds(folds), "seconds": round(sum(d.get("seconds", 0) for d in docs), 1),
              "merged_from": [str(r) for r in reports]}
    with atomic_output(output, binary=False) as tmp:
        Path(tmp).write_text(json.dumps(merged, indent=1) + "\n")
    return merged
