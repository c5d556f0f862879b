"""The ``surg segment`` driver: one method over every demo of a table, in parallel or streamed."""

from __future__ import annotations

import functools
import itertools
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

from surgcli import tables
from surgcli.doctor.run import self_check
from surgcli.errors import UsageError
from surgcli.parallel import Execution, Failure, check_failures, imap_items
from surgcli.schema import DEMOS_PER_CHUNK, complete_segments
from surgcli.schema import arms as arms_of
from surgcli.segmentation.annotations import segment_annotations
from surgcli.segmentation.common import default_arms, demo_of, demo_slices, params_of
from surgcli.segmentation.features import check_columns, table_columns
from surgcli.segmentation.learned import segment_model
from surgcli.segmentation.model import SegmenterModel, load
from surgcli.segmentation.motion import MotionParams, segment_motion
from surgcli.segmentation.phases import PhaseParams, segment_phases

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

METHODS = ("annotations", "motion", "phases", "model")


def segment_demo(df_demo: pd.DataFrame, method: str, arms: Sequence[str] | None = None,
                 per_arm: bool = False, gripper: str | None = None,
                 params: Any = None) -> pd.DataFrame:
    """Segments of one demo by ``method`` (a plain function, safe to send to workers).

    See :func:`segment` for the parameters.
    """
    import pandas as pd

    if method == "annotations":
        return segment_annotations(df_demo)
    if method == "motion":
        use = list(arms) if arms else default_arms(df_demo.columns)
        if not use:
            # per demo: the parallel driver prefixes the demo, so the parameters are quoted, not leading
            raise UsageError(f"demo {demo_of(df_demo)!r}: no arm columns ({{arm}}_x …) for `method` motion")
        if per_arm:
            return pd.concat([segment_motion(df_demo, a, params) for a in use], ignore_index=True)
        return segment_motion(df_demo, use, params)
    if method == "phases":
        col = gripper
        if col is None:
            cand = list(arms) if arms else default_arms(df_demo.columns)
            col = f"{cand[0]}_jaw" if cand else None
            if col is None or col not in df_demo.columns:
                raise UsageError("`method` phases: give `gripper` COLUMN (a jaw angle or a state_k column)")
        return segment_phases(df_demo, col, params)
    if method == "model":
        return segment_model(df_demo, params["model"], bool(params.get("probabilities", False)))
    raise UsageError(f"method: expected one of {', '.join(METHODS)}, got {method!r}", param="method")


def method_params(method: str, params: dict[str, Any]) -> Any:
    """The parameter record of ``method`` from keyword parameters (:class:`MotionParams` …).

    Raises
    ------
    UsageError
        An unknown method, or a parameter the method does not take.
    """
    if method not in METHODS:
        raise UsageError(f"method: expected one of {', '.join(METHODS)}, got {method!r}", param="method")
    if method == "annotations" and params:
        raise UsageError(f"method annotations takes no parameters, got {', '.join(sorted(params))}",
                         param="method")
    if method == "motion":
        return params_of(MotionParams, params)
    if method == "phases":
        return params_of(PhaseParams, params)
    if method == "model":
        return _model_params(params)
    return None


def check_table(columns: Sequence[str], method: str, arms: Sequence[str] | None, gripper: str | None,
                params: Any) -> None:
    """Refuse a table that lacks the arms, the gripper column or the model's feature columns asked for."""
    if arms:
        present = arms_of(columns)
        for a in arms:
            if a not in present:
                raise UsageError(f"arms {a}: no such arm; the table has {', '.join(present) or 'no arms'}",
                                 param="arms")
    if method == "model":
        check_columns(columns, params["model"].arms)
    if gripper is not None and gripper not in columns:
        raise UsageError(f"gripper {gripper}: no such column; found "
                         f"{', '.join(c for c in columns if c.startswith('state_') or c.endswith('_jaw'))}",
                         param="gripper")


def _concat_segments(parts: Iterable[pd.DataFrame]) -> pd.DataFrame:
    """One segments table from per-demo tables (gathered 256 at a time: a small DataFrame per demo costs
    kilobytes of pandas overhead); an empty table with the segments columns when there are none."""
    import pandas as pd

    blocks: list[pd.DataFrame] = []
    pending: list[pd.DataFrame] = []
    for x in parts:
        if len(x):
            pending.append(x)
        if len(pending) >= 256:
            blocks.append(pd.concat(pending, ignore_index=True))
            pending = []
    if pending:
        blocks.append(pd.concat(pending, ignore_index=True))
    if not blocks:
        cols = ["demo", "index", "label", "start", "stop", "t_start", "t_stop", "method"]
        return pd.DataFrame({c: pd.Series([], dtype=object if c in ("demo", "label", "method")
                                          else ("int64" if c in ("index", "start", "stop") else float))
                             for c in cols})
    return complete_segments(pd.concat(blocks, ignore_index=True))


def segment(demos_df: pd.DataFrame | Iterable[pd.DataFrame], method: str, arms: Sequence[str] | None = None,
            per_arm: bool = False, gripper: str | None = None, execution: Execution | None = None,
            failures: list[Any] | None = None, total: int | None = None, **params: Any) -> pd.DataFrame:
    """Segment every demo of a demonstrations table.

    Parameters
    ----------
    demos_df : DataFrame, or iterable of DataFrame
        Demonstrations table (rows of each demo contiguous), or its chunks of
        whole demos (:func:`surgcli.tables.iter_chunks`): memory then holds one
        chunk and the demos in flight, not the table.
    method : {"annotations", "motion", "phases", "model"}
    arms : sequence of str, optional
        Motion: the arms whose cues are combined (default: the PSMs, else
        every arm). Phases: the arm whose ``{arm}_jaw`` is the gripper when
        ``gripper`` is not given.
    per_arm : bool
        Motion: one segmentation per arm (``arm`` column) instead of one
        combined segmentation.
    gripper : str, optional
        Phases: the gripper column (``state_3``, ``psm1_jaw`` …).
    execution, failures : optional
        Segment the demos in ``jobs`` processes or on a Dask scheduler, progress
        counting demos (:class:`surgcli.parallel.Execution`); the table is the same.
        With ``keep_going`` a demo that fails is skipped and appended to ``failures``.
    total : int, optional
        The number of demos, for progress when ``demos_df`` is a stream.
    **params
        :class:`MotionParams` or :class:`PhaseParams` fields; for ``model``:
        ``model`` (a path, a bundled model name or a loaded SegmenterModel)
        and ``probabilities`` (bool).

    Returns
    -------
    DataFrame
        The segments table (``demo, index, label, start, stop, t_start, t_stop,
        method`` [, ``arm``]).

    Raises
    ------
    UsageError
        Unknown method or parameter, or a missing column or arm.
    DataError
        A demo whose data cannot be segmented, named.
    """
    import pandas as pd

    p = method_params(method, params)
    chunks: Iterable[pd.DataFrame] = [demos_df] if isinstance(demos_df, pd.DataFrame) else demos_df
    if isinstance(demos_df, pd.DataFrame) and total is None:
        total = len(demo_slices(demos_df))

    def demos() -> Iterable[pd.DataFrame]:
        for k, chunk in enumerate(chunks):
            if k == 0:
                check_table(list(chunk.columns), method, arms, gripper, p)
            for _, a, b in demo_slices(chunk):
                yield chunk.iloc[a:b]

    fails: list[Any] = failures if failures is not None else []
    return _concat_segments(imap_items(
        functools.partial(segment_demo, method=method, arms=arms, per_arm=per_arm, gripper=gripper, params=p),
        demos(), execution, describe=demo_of, failures=fails, total=total))


def segment_file(demos: str | os.PathLike[str], output: str | os.PathLike[str], *, method: str,
                 arms: Sequence[str] | None = None, per_arm: bool = False, gripper: str | None = None,
                 execution: Execution | None = None, demos_per_chunk: int | None = None, check: bool = False,
                 **params: Any) -> pd.DataFrame:
    """``surg segment``: stream a demonstrations table, :func:`segment` it, write the segments table.

    The demonstrations are read a chunk of whole demos at a time
    (:func:`surgcli.tables.iter_chunks`), so memory holds a chunk and the
    segments, not the table. With ``keep_going`` the segments of the demos that
    succeeded are written, then a :class:`DataError` names those that failed.
    With ``check`` the doctor's table checks (``surg doctor``) run on the
    written table against its demonstrations before it is moved into place
    (an error leaves no output). Other parameters as for :func:`segment`.

    Returns
    -------
    DataFrame
        The segments table that was written.
    """
    meta_params = params_metadata(method, **params)
    select = None
    if method == "model":  # load once, before any work; the table names the model and its training data
        params = _model_params(params)
        meta_params["data_sha256"] = params["model"].header.get("training", {}).get("data_sha256")
        needed = set(table_columns(params["model"].arms))
        select = needed.__contains__  # read only the model's columns (with demo, frame, t)
    stream = tables.iter_chunks(demos, kind="demonstrations", demos_per_chunk=demos_per_chunk or DEMOS_PER_CHUNK,
                                select=select)
    first = next(stream)  # checked before any work; its metadata names the demos
    table_meta = first.meta
    n_demos = len(table_meta.get("demos") or {}) or None
    failures: list[Failure] = []
    seen = 0

    def frames() -> Iterator[pd.DataFrame]:
        nonlocal seen
        for c in itertools.chain([first], stream):
            seen += int(c.df["demo"].nunique())
            yield c.df

    segs = segment(frames(), method, arms=arms, per_arm=per_arm,
                   gripper=gripper, execution=execution, failures=failures, total=n_demos, **params)
    meta = {
        "kind": "segments",
        "source": {"demonstrations": str(demos), "method": method, "arms": list(arms) if arms else None,
                   "gripper": gripper, "params": meta_params},
        "rate_hz": table_meta.get("rate_hz"),
        "demos": {d: (table_meta.get("demos") or {}).get(d, {}) for d in segs["demo"].unique()},
    }
    tables.write_table(segs, meta, output, verify=self_check("segments", output) if check else None)
    if failures:
        check_failures(failures, seen, "demos")
    return segs


def _model_params(params: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(params) - {"model", "probabilities"})
    if unknown:
        raise UsageError(f"method model takes model and probabilities, got {', '.join(unknown)}", param="method")
    m = params.get("model")
    if m is None:
        raise UsageError("model: method model needs a model file or a bundled model name", param="model")
    return {"model": m if isinstance(m, SegmenterModel) else load(m),
            "probabilities": bool(params.get("probabilities", False))}


def params_metadata(method: str, **params: Any) -> dict[str, Any]:
    """The effective parameters of ``method`` (defaults filled in), for the table metadata."""
    if method == "model":
        m = params.get("model")
        hdr = getattr(m, "header", None)
        return {"model": str(m) if hdr is None else "<SegmenterModel>",
                "probabilities": bool(params.get("probabilities", False)),
                **({"data_sha256": hdr["training"]["data_sha256"]} if hdr and "training" in hdr else {})}
    if method == "motion":
        return asdict(params_of(MotionParams, params))
    if method == "phases":
        return asdict(params_of(PhaseParams, params))
    return {}
