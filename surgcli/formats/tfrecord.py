"""TFRecord files and ``tf.train.Example`` messages, without TensorFlow.

A TFRecord file is a sequence of records::

    uint64 length            little-endian
    uint32 masked_crc32c(length bytes)
    byte   data[length]
    uint32 masked_crc32c(data)

Both checksums are verified, and the length is bounded by the bytes left in
the file (and :data:`MAX_RECORD`) before anything is allocated, so a flipped
bit or a truncated shard is refused with the shard, record index and byte
offset instead of read as garbage. CRC-32C is computed by ``google-crc32c``
(C, several GB/s).

``tf.train.Example`` is parsed with ``protobuf``; its descriptor is built here
in Python (``descriptor_pb2``) in a private pool, so neither ``protoc`` nor
TensorFlow is needed and nothing clashes with a real ``tensorflow`` package.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from surgcli.errors import DataError

#: Largest record accepted, bytes (a length field above it is taken as corruption).
MAX_RECORD = 1 << 31
_MASK_DELTA = 0xA282EAD8


def crc32c(data: bytes | memoryview) -> int:
    """CRC-32C (Castagnoli) of ``data``."""
    import google_crc32c

    return int(google_crc32c.value(bytes(data) if isinstance(data, memoryview) else data))


def masked_crc(data: bytes | memoryview) -> int:
    """TFRecord's masked CRC-32C: rotate right by 15 bits and add ``0xa282ead8``."""
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + _MASK_DELTA) & 0xFFFFFFFF


def iter_records(path: str | Path, verify: bool = True) -> Iterator[tuple[int, int, bytes]]:
    """Yield ``(index, byte_offset, data)`` for each record of a TFRecord file, one at a time.

    Parameters
    ----------
    path : path
        An uncompressed TFRecord file.
    verify : bool
        Check both CRCs of every record (default). ``False`` only skips the
        data CRC (the length CRC is always checked).

    Raises
    ------
    DataError
        ``{path}: record {i} at byte {offset}: …`` for a truncated record, an
        implausible length, or a CRC mismatch.
    """
    p = Path(path)
    size = p.stat().st_size
    with open(p, "rb") as f:
        i = 0
        off = 0
        while off < size:
            head = f.read(12)
            where = f"{p}: record {i} at byte {off}"
            if len(head) < 12:
                raise DataError(f"{where}: truncated header ({len(head)} of 12 bytes; the shard is cut short)")
            length, lcrc = struct.unpack("<QI", head)
            if masked_crc(head[:8]) != lcrc:
                raise DataError(f"{where}: length CRC-32C mismatch (the shard is corrupted)")
            left = size - off - 16
            if length > left or length > MAX_RECORD:
                raise DataError(f"{where}: length field says {length} bytes but {max(left, 0)} are left "
                                "(the shard is truncated)")
            data = f.read(length)
            tail = f.read(4)
            if len(data) < length or len(tail) < 4:
                raise DataError(f"{where}: truncated record (the shard is cut short)")
            if verify and masked_crc(data) != struct.unpack("<I", tail)[0]:
                raise DataError(f"{where}: data CRC-32C mismatch (the record is corrupted)")
            yield i, off, data
            off += 16 + length
            i += 1


def count_records(path: str | Path) -> int:
    """Number of records of a TFRecord file, reading only the headers (length CRCs checked)."""
    p = Path(path)
    size = p.stat().st_size
    n = 0
    off = 0
    with open(p, "rb") as f:
        while off < size:
            f.seek(off)
            head = f.read(12)
            if len(head) < 12:
                raise DataError(f"{p}: record {n} at byte {off}: truncated header (the shard is cut short)")
            length, lcrc = struct.unpack("<QI", head)
            if masked_crc(head[:8]) != lcrc:
                raise DataError(f"{p}: record {n} at byte {off}: length CRC-32C mismatch (the shard is corrupted)")
            if length > size - off - 16:
                raise DataError(f"{p}: record {n} at byte {off}: length field says {length} bytes but "
                                f"{max(size - off - 16, 0)} are left (the shard is truncated)")
            off += 16 + length
            n += 1
    return n


def encode_record(data: bytes) -> bytes:
    """One TFRecord record framing ``data``."""
    head = struct.pack("<Q", len(data))
    return head + struct.pack("<I", masked_crc(head)) + data + struct.pack("<I", masked_crc(data))


def write_records(path: str | Path, records: Iterable[bytes]) -> int:
    """Write records to a TFRecord file (not atomically: callers write into a temporary folder).

    Returns the number of records written.
    """
    n = 0
    with open(path, "wb") as f:
        for r in records:
            f.write(encode_record(r))
            n += 1
    return n


# --- tf.train.Example ----------------------------------------------------------

_CLASSES: dict[str, Any] = {}


def _example_classes() -> dict[str, Any]:
    """Message classes of tensorflow/core/example/{example,feature}.proto, built in a private pool."""
    if _CLASSES:
        return _CLASSES
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    F = descriptor_pb2.FieldDescriptorProto
    fdp = descriptor_pb2.FileDescriptorProto(name="surgcli/tf_example.proto", package="surgcli.tf",
                                             syntax="proto3")

    def msg(name: str, fields: list[tuple[str, int, int, int, str | None, int | None]]) -> Any:
        m = fdp.message_type.add(name=name)
        for fname, num, label, ftype, tname, oneof in fields:
            fd = m.field.add(name=fname, number=num, label=label, type=ftype)
            if tname:
                fd.type_name = tname
            if oneof is not None:
                fd.oneof_index = oneof
        return m

    rep, opt = F.LABEL_REPEATED, F.LABEL_OPTIONAL
    msg("BytesList", [("value", 1, rep, F.TYPE_BYTES, None, None)])
    msg("FloatList", [("value", 1, rep, F.TYPE_FLOAT, None, None)])
    msg("Int64List", [("value", 1, rep, F.TYPE_INT64, None, None)])
    feat = msg("Feature", [("bytes_list", 1, opt, F.TYPE_MESSAGE, ".surgcli.tf.BytesList", 0),
                           ("float_list", 2, opt, F.TYPE_MESSAGE, ".surgcli.tf.FloatList", 0),
                           ("int64_list", 3, opt, F.TYPE_MESSAGE, ".surgcli.tf.Int64List", 0)])
    feat.oneof_decl.add(name="kind")
    feats = msg("Features", [("feature", 1, rep, F.TYPE_MESSAGE, ".surgcli.tf.Features.FeatureEntry", None)])
    entry = feats.nested_type.add(name="FeatureEntry")
    entry.field.add(name="key", number=1, label=opt, type=F.TYPE_STRING)
    entry.field.add(name="value", number=2, label=opt, type=F.TYPE_MESSAGE, type_name=".surgcli.tf.Feature")
    entry.options.map_entry = True
    msg("Example", [("features", 1, opt, F.TYPE_MESSAGE, ".surgcli.tf.Features", None)])
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    for name in ("Example", "Feature", "Features", "BytesList", "FloatList", "Int64List"):
        _CLASSES[name] = message_factory.GetMessageClass(pool.FindMessageTypeByName(f"surgcli.tf.{name}"))
    return _CLASSES


def parse_example(data: bytes, where: str = "<record>") -> Mapping[str, Any]:
    """Parse a serialised ``tf.train.Example``; return its ``features.feature`` map (key -> Feature).

    Raises
    ------
    DataError
        If ``data`` is not a valid Example.
    """
    from google.protobuf.message import DecodeError

    ex = _example_classes()["Example"]()
    try:
        ex.ParseFromString(data)
    except DecodeError as exc:
        raise DataError(f"{where}: not a tf.train.Example ({exc})") from None
    return ex.features.feature  # type: ignore[no-any-return]


def feature_values(feature: Any) -> tuple[str, Any]:
    """``(kind, values)`` of a Feature: ``("float", ndarray float32)``, ``("int64", ndarray int64)``,
    ``("bytes", list of bytes)`` or ``("none", [])``."""
    kind = feature.WhichOneof("kind")
    if kind == "float_list":
        return "float", np.array(feature.float_list.value, dtype=np.float32)
    if kind == "int64_list":
        return "int64", np.array(feature.int64_list.value, dtype=np.int64)
    if kind == "bytes_list":
        return "bytes", list(feature.bytes_list.value)
    return "none", []


def encode_example(features: Mapping[str, Any]) -> bytes:
    """Serialise a ``tf.train.Example`` from ``{key: values}``.

    Values: a float ndarray (-> FloatList, float32), an int or bool ndarray
    (-> Int64List), or a list of ``bytes``/``str`` (-> BytesList, UTF-8).
    """
    cls = _example_classes()
    ex = cls["Example"]()
    fmap = ex.features.feature
    for key, vals in features.items():
        f = fmap[key]
        if isinstance(vals, np.ndarray) and vals.dtype.kind == "f":
            f.float_list.value.extend(vals.astype(np.float32).ravel().tolist())
            f.float_list.SetInParent()
        elif isinstance(vals, np.ndarray) and vals.dtype.kind in "biu":
            f.int64_list.value.extend(vals.astype(np.int64).ravel().tolist())
            f.int64_list.SetInParent()
        else:
            items = [v.encode() if isinstance(v, str) else bytes(v) for v in vals]
            f.bytes_list.value.extend(items)
            if not items:
                f.bytes_list.SetInParent()
    return ex.SerializeToString(deterministic=True)  # type: ignore[no-any-return]
