"""The one reader interface every input format implements.

A format turns SOURCE paths into *items* (one recording, trial, bag or shard:
the unit of parallel work and of error reports) and reads one item into one or
more :class:`Demo` objects. :func:`surgcli.ingest.ingest` drives them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


@dataclass
class ReadOptions:
    """Options shared by readers; format-specific ones go in ``extra``.

    Attributes
    ----------
    lenient : bool
        Clip or skip malformed lines instead of failing, and count them.
    extra : dict
        Format options by name (``clock``, ``rate``, ``split``, ``images``,
        ``state_names``, ``column_map``, ``arm`` …).
    """

    lenient: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def get(self, key: str, default: Any = None) -> Any:
        return self.extra.get(key, default)


@dataclass
class Demo:
    """One demonstration read from a source.

    Attributes
    ----------
    name : str
        The demo id (``Suturing_B002``, a bag's stem, ``train/000012``).
    df : DataFrame
        Rows in schema order, with ``frame`` and ``t`` (and any per-arm or step
        columns) but *without* the ``demo`` column, which the assembler adds.
    info : dict
        Entry for the ``demos`` metadata (task, surgeon, trial, skill, split …).
    arms : dict
        Per-arm metadata: ``{arm: {"frame": str, "units": {...}}}``.
    rate_hz : float or None
        Nominal sample rate if the source is regular.
    notes : list of str
        Things to tell the user on stderr (e.g. "no transcription").
    """

    name: str
    df: pd.DataFrame
    info: dict[str, Any] = field(default_factory=dict)
    arms: dict[str, Any] = field(default_factory=dict)
    rate_hz: float | None = None
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Item:
    """A unit of reading work: one recording, trial, bag or shard.

    ``paths`` are the files that make it up; ``name`` is what errors and
    progress call it; ``key`` carries format-specific extras (hashable).
    """

    name: str
    paths: tuple[Path, ...]
    key: tuple[Any, ...] = ()


class Format(ABC):
    """An input format: detection, planning into items, and reading an item."""

    name: ClassVar[str]
    description: ClassVar[str]
    #: Kind of table the format produces (``demonstrations``; ``frames`` for image streams).
    kind: ClassVar[str] = "demonstrations"

    @abstractmethod
    def detect(self, path: Path) -> bool:
        """Whether ``path`` (file or folder) looks like this format. Cheap."""

    @abstractmethod
    def plan(self, sources: list[Path], options: ReadOptions) -> list[Item]:
        """Split the SOURCE paths into items, in a deterministic order."""

    @abstractmethod
    def read(self, item: Item, options: ReadOptions) -> list[Demo]:
        """Read one item into demos. Raises :class:`~surgcli.errors.DataError` on bad data."""

    def source_metadata(self, sources: list[Path], options: ReadOptions) -> dict[str, Any]:
        """The ``source`` entry of the table metadata."""
        return {"format": self.name, "paths": [str(p) for p in sources]}
