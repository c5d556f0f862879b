"""``surg ingest`` as a library function: sources in, one demonstrations table out.

Work is planned into items (recordings, trials, bags, shards) by the format and
read item by item, so callers can parallelise or report progress per item.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from surgcli import formats
from surgcli.errors import DataError, UsageError
from surgcli.formats.base import Demo, Format, Item, ReadOptions
from surgcli.schema import Table, arm_field_order, arm_of_column, arms, new_metadata

log = logging.getLogger("surgcli")


def plan(sources: Sequence[str | Path], format: str | None = None,
         options: ReadOptions | None = None) -> tuple[Format, list[Item]]:
    """Choose the format of ``sources`` and split them into items.

    Parameters
    ----------
    sources : sequence of path
        Files or folders given on the command line.
    format : str, optional
        A registered format name; auto-detected from the first source if omitted.
    """
    if not sources:
        raise UsageError("ingest: give at least one SOURCE")
    paths = [Path(s) for s in sources]
    for p in paths:
        if not p.exists():
            raise UsageError(f"{p}: no such file or folder")
    opts = options or ReadOptions()
    fmt = formats.get_format(format) if format else formats.detect(paths[0])
    if format is None:
        for p in paths[1:]:
            other = formats.detect(p)
            if other.name != fmt.name:
                raise UsageError(f"{p}: looks like {other.name}, but {paths[0]} looks like {fmt.name}; "
                                 "ingest one format at a time or give --format")
    items = fmt.plan(paths, opts)
    if not items:
        raise DataError(f"{', '.join(map(str, paths))}: no {fmt.name} recordings found")
    return fmt, items


def read_item(format_name: str, item: Item, options: ReadOptions) -> list[Demo]:
    """Read one item with the named format (a plain function, safe to send to workers)."""
    return formats.get_format(format_name).read(item, options)


_LEAD = ["demo", "frame", "t", "stamp_ns"]


def demo_frame(demo: Demo) -> Any:
    """The rows of one demo with its ``demo`` column, in schema column order."""
    df = demo.df.copy()
    df.insert(0, "demo", demo.name)
    cols = list(df.columns)
    lead = [c for c in _LEAD if c in cols]
    arm_cols = []
    for a in arms(cols):
        mine = [c for c in cols if (ac := arm_of_column(c)) is not None and ac[0] == a]
        arm_cols.extend(sorted(mine, key=lambda c: arm_field_order(c[len(a) + 1:])))
    rest = [c for c in cols if c not in lead and c not in arm_cols]
    return df[lead + arm_cols + rest]


def assemble(demos: Iterable[Demo], fmt: Format, sources: Sequence[str | Path],
             options: ReadOptions) -> Table:
    """Join demos into one demonstrations table with its metadata.

    Raises
    ------
    DataError
        If two demos share a name.
    """
    import pandas as pd

    frames = []
    demos_meta: dict[str, Any] = {}
    arms_meta: dict[str, Any] = {}
    rates = set()
    for d in demos:
        if d.name in demos_meta:
            raise DataError(f"demo {d.name!r} appears twice in the sources")
        for note in d.notes:
            log.info(note)
        frames.append(demo_frame(d))
        demos_meta[d.name] = d.info
        for a, m in d.arms.items():
            arms_meta.setdefault(a, m)
        rates.add(d.rate_hz)
    if not frames:
        raise DataError("no demonstrations were read")
    df = pd.concat(frames, ignore_index=True, sort=False) if len(frames) > 1 else frames[0].reset_index(drop=True)
    meta = new_metadata(
        getattr(fmt, "kind", "demonstrations"),
        source=fmt.source_metadata([Path(s) for s in sources], options),
        rate_hz=rates.pop() if len(rates) == 1 else None,
        arms=arms_meta,
        demos=demos_meta,
    )
    return Table(df=df, meta=meta)


def ingest(sources: Sequence[str | Path], format: str | None = None,
           options: ReadOptions | None = None,
           on_item: Callable[[Iterable[Item]], Iterable[Item]] | None = None) -> Table:
    """Read ``sources`` into one demonstrations table.

    Parameters
    ----------
    sources : sequence of path
        Files or folders (a JIGSAWS root, task folder or kinematics file; dVRK
        CSV files; …).
    format : str, optional
        Registered format name (``surg ingest --format``); auto-detected if omitted.
    options : ReadOptions, optional
        Reader options (``lenient`` and format extras).
    on_item : callable, optional
        Wraps the item iterator (used by the CLI for a progress bar).

    Returns
    -------
    Table
        Validated-on-write demonstrations table (``write_table`` checks it).
    """
    opts = options or ReadOptions()
    fmt, items = plan(sources, format, opts)
    it: Iterable[Item] = on_item(items) if on_item else items
    demos: list[Demo] = []
    for item in it:
        demos.extend(read_item(fmt.name, item, opts))
    return assemble(demos, fmt, sources, opts)
