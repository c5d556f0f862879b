"""dVRK ROS 1 bags (``.bag``, format 2.0) with CRTK or dVRK 1.x topics.

SOURCE is a ``.bag`` file (one demo, named after its stem) or a folder of them
(one demo per bag, in natural name order). The container is read with
``rosbags`` (pure Python, no ROS installation); the CRTK messages are decoded
in batches by :mod:`surgcli.formats.crtk` and brought onto one clock there.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from surgcli.errors import DataError
from surgcli.formats import crtk
from surgcli.formats.base import Demo, Format, Item, ReadOptions

MAGIC = b"#ROSBAG V2.0"


def _natural(p: Path) -> list[Any]:
    return [int(s) if s.isdigit() else s for s in re.split(r"([0-9]+)", p.name)]


def is_bag_file(path: Path) -> bool:
    """Whether ``path`` starts with the ROS 1 bag 2.0 magic."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def read_bag(path: Path, name: str, options: ReadOptions) -> Demo:
    """Read the CRTK topics of one ROS 1 bag into one demo.

    Raises
    ------
    DataError
        Not a bag, a truncated or unindexed bag, or no CRTK arm topics.
    """
    from rosbags.rosbag1 import Reader
    from rosbags.rosbag1.reader import ReaderError

    if not is_bag_file(path):
        raise DataError(f"{path}: not a ROS 1 bag (expected the header {MAGIC.decode()!r})")
    try:
        with Reader(path) as reader:
            counts: dict[str, list[Any]] = {}
            for c in reader.connections:
                e = counts.setdefault(c.topic, [c.msgtype, 0])
                e[1] += c.msgcount
            found = [(t, v[0], v[1]) for t, v in counts.items()]
            crtk_topics, skipped = crtk.select_topics(found)
            if not crtk_topics:
                raise crtk.no_arm_topics(str(path), found)
            conns = [c for c in reader.connections if c.topic in crtk_topics]
            recv: dict[str, list[int]] = {t: [] for t in crtk_topics}
            msgs: dict[str, list[bytes]] = {t: [] for t in crtk_topics}
            for conn, stamp, raw in reader.messages(connections=conns):
                recv[conn.topic].append(stamp)
                msgs[conn.topic].append(raw)
    except ReaderError as exc:
        raise DataError(f"{path}: unreadable ROS 1 bag ({exc})") from None
    topics = [crtk.Topic(name=t, msgtype=counts[t][0], recv_ns=np.asarray(recv[t], dtype=np.int64),
                         messages=msgs[t], ros1=True) for t in crtk_topics if msgs[t]]
    demo = crtk.build_demo(name, topics, str(path), options, found,
                           info={"source": [str(path)], "container": "ros1-bag"})
    demo.notes.extend(skipped)
    return demo


class RosbagFormat(Format):
    """dVRK ROS 1 bags."""

    name = "dvrk-bag"
    description = "dVRK ROS 1 .bag files (CRTK or dVRK 1.x topics)"

    def detect(self, path: Path) -> bool:
        if path.is_file():
            return path.suffix == ".bag" or is_bag_file(path)
        if path.is_dir():
            return any(path.glob("*.bag"))
        return False

    def plan(self, sources: list[Path], options: ReadOptions) -> list[Item]:
        items: list[Item] = []
        for src in sources:
            files = [src] if src.is_file() else sorted((p for p in src.glob("*.bag") if p.is_file()), key=_natural)
            items.extend(Item(name=p.stem, paths=(p,)) for p in files)
        demo = options.get("demo")
        if demo and len(items) == 1:
            items = [Item(name=str(demo), paths=items[0].paths)]
        return items

    def read(self, item: Item, options: ReadOptions) -> list[Demo]:
        return [read_bag(item.paths[0], item.name, options)]
