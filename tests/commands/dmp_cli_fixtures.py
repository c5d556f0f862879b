"""Tables for the learn-dmp / rollout / export CLI tests: real JIGSAWS gestures and synthetic segments."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from surgcli.schema import new_metadata
from surgcli.tables import write_table
from tests.dmp_fixtures import demos_table, smooth_segment


def gesture_segments(demos: pd.DataFrame) -> pd.DataFrame:
    """Segments from the run lengths of the ``gesture`` column (unlabelled frames skipped)."""
    rows = []
    for demo, g in demos.groupby("demo", sort=False):
        ges = g["gesture"].astype(object).where(g["gesture"].notna(), None).to_numpy()
        fr = g["frame"].to_numpy()
        change = np.flatnonzero(ges[1:] != ges[:-1]) + 1
        starts = np.concatenate([[0], change])
        stops = np.concatenate([change, [len(ges)]])
        index = 0
        for a, b in zip(starts, stops, strict=True):
            if ges[a] is None:
                continue
            rows.append({"demo": str(demo), "index": index, "label": str(ges[a]), "start": int(fr[a]),
                         "stop": int(fr[b - 1]) + 1, "method": "annotations"})
            index += 1
    return pd.DataFrame(rows)


def write_jigsaws_tables(kinematics: Path, out: Path) -> tuple[Path, Path, pd.DataFrame, pd.DataFrame]:
    """Ingest one JIGSAWS trial and write ``demos.parquet`` and ``segments.parquet`` in ``out``."""
    from surgcli.ingest import ingest

    t = ingest([kinematics])
    segs = gesture_segments(t.df)
    d, s = out / "demos.parquet", out / "segments.parquet"
    write_table(t.df, t.meta, d)
    write_table(segs, {"kind": "segments"}, s)
    return d, s, t.df, segs


def write_synthetic_tables(out: Path) -> tuple[Path, Path]:
    """Two smooth synthetic segments (psmr) as demos.parquet and segments.parquet."""
    demos, segs = demos_table([smooth_segment(n=150), smooth_segment(n=120, move=(-0.01, 0.03, 0.0),
                                                                      origin=(0.0, 0.0, 0.0))])
    d, s = out / "synth_demos.parquet", out / "synth_segments.parquet"
    write_table(demos, new_metadata("demonstrations", rate_hz=None), d)
    write_table(segs, {"kind": "segments"}, s)
    return d, s


def learn_synthetic_library(out: Path) -> Path:
    """``surg learn-dmp`` of :func:`write_synthetic_tables` in ``out``: the library's lib.json."""
    from surgcli.cli import app
    from tests.helpers import SurgRunner

    demos, segments = write_synthetic_tables(out)
    lib = out / "lib.json"
    r = SurgRunner().invoke(app, ["learn-dmp", str(demos), str(segments), "-o", str(lib)])
    assert r.exit_code == 0, r.stderr
    return lib
