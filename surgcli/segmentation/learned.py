"""Gestures predicted by a trained segmenter (``method="model"``): runs of the labels of
:class:`surgcli.segmentation.model.SegmenterModel` (its most probable class, or its decoder's
path), optionally with the mean probability of every class over each segment (``p_<class>``
columns)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from surgcli.segmentation.common import demo_of, sample_rate, segment_rows

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


def segment_model(df_demo: pd.DataFrame, model: Any, probabilities: bool = False) -> pd.DataFrame:
    """Segments of one demo predicted by a trained segmenter.

    Parameters
    ----------
    df_demo : DataFrame
        Rows of one demo with the model's feature columns (``{arm}_x`` … ``{arm}_jaw``).
    model : SegmenterModel
        A loaded model (:func:`surgcli.segmentation.model.load`).
    probabilities : bool
        Add ``p_<class>`` columns: each class's mean probability over the segment's frames.

    Returns
    -------
    DataFrame
        Segments (``method = "model"``), one per run of the model's labels (the most
        probable class, or with a decoder the Viterbi path).
    """
    demo = demo_of(df_demo)
    t = df_demo["t"].to_numpy(dtype=float)
    prob, code = model.label_demo(df_demo, sample_rate(t, demo))
    n = len(code)
    cuts = np.concatenate([[0], np.flatnonzero(code[1:] != code[:-1]) + 1, [n]])
    classes = model.classes
    rows = segment_rows(demo, [int(c) for c in cuts], [classes[code[a]] for a in cuts[:-1]],
                 df_demo["frame"].to_numpy(dtype=np.int64), t, "model", None)
    if probabilities:
        sums = np.add.reduceat(prob.astype(np.float64), cuts[:-1], axis=0)
        means = sums / np.diff(cuts)[:, None]
        for k, c in enumerate(classes):
            rows[f"p_{c}"] = means[:, k]
    return rows
