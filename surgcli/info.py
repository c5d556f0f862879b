"""``surg info`` as a library function: a summary of any surgcli table or library."""

from __future__ import annotations

import os
from typing import Any

import numpy as np


def summarize(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarise a demonstrations, segments, objects or frames table.

    Returns
    -------
    dict
        ``kind``, ``schema_version``, ``demos`` (count), ``rows`` and, by kind:
        samples, duration (s), rate (Hz), arms and columns, gesture counts;
        or segment counts per label and mean duration.
    """
    from surgcli.schema import arms, read_table

    p = str(path)
    if p.endswith(".json") or (p.endswith(".parquet") and _is_library(p)):
        from surgcli import library

        return library.summarize(library.read_library(p))  # type: ignore[attr-defined]
    table = read_table(path)
    df, meta = table.df, table.meta
    out: dict[str, Any] = {"path": p, "kind": table.kind, "schema_version": meta.get("schema_version"),
                           "rows": int(len(df)), "demos": int(df["demo"].nunique()) if len(df) else 0}
    if table.kind == "demonstrations":
        per: list[dict[str, Any]] = []
        for name, g in df.groupby("demo", sort=False):
            t = g["t"].to_numpy(dtype=float)
            dt = np.diff(t)
            per.append({"demo": name, "samples": int(len(g)),
                        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
                        "rate_hz": float(1.0 / np.median(dt)) if len(dt) else None})
        out["samples"] = int(len(df))
        out["duration_s"] = float(sum(d["duration_s"] for d in per))
        out["rate_hz"] = meta.get("rate_hz")
        out["arms"] = {a: [c[len(a) + 1:] for c in df.columns if c.startswith(a + "_")] for a in arms(df.columns)}
        out["columns"] = list(map(str, df.columns))
        if "gesture" in df.columns:
            counts = df["gesture"].dropna().value_counts()
            out["gesture_frames"] = {str(k): int(v) for k, v in sorted(counts.items(), key=_gkey)}
            out["unlabelled_frames"] = int(df["gesture"].isna().sum())
        out["per_demo"] = per
        out["source"] = meta.get("source")
    elif table.kind == "segments":
        dur = (df["stop"] - df["start"]).to_numpy()
        out["segments"] = int(len(df))
        out["methods"] = sorted(map(str, df["method"].unique()))
        out["labels"] = {str(k): int(v) for k, v in sorted(df["label"].value_counts().items(), key=_gkey)}
        out["mean_frames"] = float(dur.mean()) if len(dur) else 0.0
    else:
        out["columns"] = list(map(str, df.columns))
    return out


def _gkey(kv: tuple[Any, Any]) -> tuple[str, int]:
    k = str(kv[0])
    digits = "".join(ch for ch in k if ch.isdigit())
    return (k.rstrip("0123456789"), int(digits) if digits else -1)


def _is_library(path: str) -> bool:
    try:
        import pyarrow.parquet as pq

        md = pq.read_schema(path).metadata or {}
    except Exception:
        return False
    return b"surgcli.action-library" in md or b"surgcli_library" in md
