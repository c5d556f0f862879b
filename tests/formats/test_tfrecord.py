"""TFRecord framing (both CRC-32C checks, bounded lengths) and tf.train.Example parsing."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surgcli.errors import DataError
from surgcli.formats import tfrecord
from tests.conftest import need_shared

OCTO = Path("rlds-octo-debug/tests/debug_dataset/bridge_dataset/1.0.0")


def crc32c_bitwise(data: bytes) -> int:
    """Reference CRC-32C, bit by bit (reflected polynomial 0x82F63B78)."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def test_crc32c_known_answer():
    assert tfrecord.crc32c(b"123456789") == 0xE3069283           # the standard check value
    assert tfrecord.crc32c(b"") == 0


@settings(max_examples=50, deadline=None)
@given(st.binary(max_size=200))
def test_crc32c_matches_bitwise_reference(data):
    assert tfrecord.crc32c(data) == crc32c_bitwise(data)
    c = crc32c_bitwise(data)
    assert tfrecord.masked_crc(data) == ((((c >> 15) | (c << 17)) & 0xFFFFFFFF) + 0xA282EAD8) & 0xFFFFFFFF


@settings(max_examples=30, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=8))
def test_records_round_trip(tmp_path_factory, records):
    p = tmp_path_factory.mktemp("tf") / "r.tfrecord"
    assert tfrecord.write_records(p, records) == len(records)
    back = list(tfrecord.iter_records(p))
    assert [d for _, _, d in back] == records
    assert tfrecord.count_records(p) == len(records)
    offsets = np.cumsum([0] + [16 + len(r) for r in records])[:-1]
    assert [o for _, o, _ in back] == offsets.tolist()


def _file(tmp_path: Path, n: int = 3) -> tuple[Path, bytes]:
    p = tmp_path / "x.tfrecord"
    tfrecord.write_records(p, [bytes([i]) * (10 + i) for i in range(n)])
    return p, p.read_bytes()


def test_flipped_data_byte(tmp_path):
    p, raw = _file(tmp_path)
    off = 16 + 10 + 12 + 3            # record 1, 4th data byte
    bad = bytearray(raw)
    bad[off] ^= 0x01
    p.write_bytes(bytes(bad))
    with pytest.raises(DataError, match=r"x.tfrecord: record 1 at byte 26: data CRC-32C mismatch") as e:
        list(tfrecord.iter_records(p))
    assert "\n" not in str(e.value)


def test_flipped_length_byte(tmp_path):
    p, raw = _file(tmp_path)
    bad = bytearray(raw)
    bad[26] ^= 0x80                   # record 1's length field
    p.write_bytes(bytes(bad))
    with pytest.raises(DataError, match=r"record 1 at byte 26: length CRC-32C mismatch"):
        list(tfrecord.iter_records(p))
    with pytest.raises(DataError, match=r"record 1 at byte 26: length CRC-32C mismatch"):
        tfrecord.count_records(p)


def test_truncated_file(tmp_path):
    p, raw = _file(tmp_path)
    for cut, msg in ((len(raw) - 2, "record 2 at byte 53: length field says 12 bytes but 10 are left"),
                     (60, "record 2 at byte 53: truncated header")):
        p.write_bytes(raw[:cut])
        with pytest.raises(DataError, match=msg):
            list(tfrecord.iter_records(p))


def test_huge_length_with_valid_crc_is_bounded(tmp_path):
    """A length field whose own CRC is right but that exceeds the file is refused before reading."""
    head = struct.pack("<Q", 1 << 40)
    p = tmp_path / "big.tfrecord"
    p.write_bytes(head + struct.pack("<I", tfrecord.masked_crc(head)) + b"abc")
    with pytest.raises(DataError, match=r"record 0 at byte 0: length field says 1099511627776 bytes"):
        list(tfrecord.iter_records(p))


def _varint(n: int) -> bytes:
    out = b""
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out += bytes([b | 0x80])
        else:
            return out + bytes([b])


def _ld(field: int, payload: bytes) -> bytes:
    return _varint(field << 3 | 2) + _varint(len(payload)) + payload


def test_parse_hand_built_example():
    """Wire bytes built by hand from feature.proto / example.proto parse to the intended values."""
    floats = _ld(2, _ld(1, struct.pack("<3f", 1.5, -2.0, 0.25)))               # Feature{float_list{packed}}
    ints = _ld(3, _ld(1, b"".join(_varint(v) for v in (1, 0, 7))))          # Feature{int64_list{packed}}
    text = _ld(1, _ld(1, b"put carrot") + _ld(1, b"on plate"))               # Feature{bytes_list}
    entries = b"".join(_ld(1, _ld(1, k) + _ld(2, v)) for k, v in
                       ((b"steps/action", floats), (b"steps/is_first", ints), (b"steps/text", text)))
    ex = _ld(1, entries)
    fm = tfrecord.parse_example(ex)
    kind, v = tfrecord.feature_values(fm["steps/action"])
    assert kind == "float" and v.tolist() == [1.5, -2.0, 0.25]
    kind, v = tfrecord.feature_values(fm["steps/is_first"])
    assert kind == "int64" and v.tolist() == [1, 0, 7]
    kind, v = tfrecord.feature_values(fm["steps/text"])
    assert kind == "bytes" and v == [b"put carrot", b"on plate"]


def test_encode_parse_round_trip():
    vals = {"a": np.array([1.0, 2.5], np.float32), "b": np.array([True, False]), "c": ["x", b"\xff"],
            "e": np.zeros(0, np.float32)}
    fm = tfrecord.parse_example(tfrecord.encode_example(vals))
    assert tfrecord.feature_values(fm["a"])[1].tolist() == [1.0, 2.5]
    assert tfrecord.feature_values(fm["b"])[1].tolist() == [1, 0]
    assert tfrecord.feature_values(fm["c"])[1] == [b"x", b"\xff"]
    assert tfrecord.feature_values(fm["e"])[0] == "float"


def test_not_an_example():
    with pytest.raises(DataError, match="not a tf.train.Example"):
        tfrecord.parse_example(b"\xff\xff\xff", "s: record 0")


def test_octo_shard(shared_data):
    p = need_shared(shared_data / OCTO / "bridge_dataset-train.tfrecord-00000-of-00001")
    n = 0
    for _i, _off, data in tfrecord.iter_records(p):
        fm = tfrecord.parse_example(data)
        kind, act = tfrecord.feature_values(fm["steps/action"])
        assert kind == "float" and act.size == 70
        assert act.reshape(10, 7)[0, 6] == 1.0
        assert tfrecord.feature_values(fm["steps/is_first"])[1].tolist() == [1] + [0] * 9
        n += 1
    assert n == 25 == tfrecord.count_records(p)
