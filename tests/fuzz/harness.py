"""What every fuzz case checks, and the byte-level mutations they share (fixed seeds, no wall time).

A case runs one ``surg`` command in-process on a damaged input. It either succeeds (exit 0: the damage
was harmless, e.g. a digit changed) or is refused; a refusal must be exit 1 or 2 with exactly one
``surg: error:`` line (warnings and notes are ``surg: …`` lines too; ``Try 'surg …'`` may follow a usage
error), no traceback, no raw exception text, no output file (nor a temporary one left behind), every
input byte-identical, and the process's peak resident memory under :data:`MAX_RSS`.
"""

from __future__ import annotations

import hashlib
import random
import re
import resource
import struct
import sys
import zlib
from collections.abc import Sequence
from pathlib import Path

from surgcli.cli import app
from tests.helpers import SurgRunner

#: Resident memory a fuzz test may add at its peak to what its process held when it began. The
#: high-water mark is reset before every test (:func:`reset_peak_rss`, an autouse fixture in
#: ``conftest.py``), so what an earlier test of the same worker allocated or still holds (torch and a
#: training run, say) does not count against this one.
MAX_RSS = 1 << 30
RAW = re.compile(r"Traceback|internal error|\b[A-Z][A-Za-z]*(Error|Exception|Warning): |\bError: |"
                 r"unpack_from|Errno|index-sized|codec can't")


_STATUS = Path("/proc/self/status")
_baseline = [0]


def _status_kb(key: str) -> int | None:
    try:
        for line in _STATUS.read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def reset_peak_rss() -> bool:
    """Start a new measurement: the peak resident set size is reset to the current one (Linux:
    ``clear_refs`` 5), which becomes the baseline of :func:`peak_rss`.

    Returns False where the system cannot (then :func:`peak_rss` is the whole process's peak).
    """
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        _baseline[0] = 0
        return False
    _baseline[0] = (_status_kb("VmRSS") or 0) * 1024
    return True


def peak_rss() -> int:
    """Resident memory added at the peak since :func:`reset_peak_rss`, bytes (where the peak cannot
    be reset: the process's whole peak)."""
    hwm = _status_kb("VmHWM")
    if hwm is None:
        ru = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return int(ru if sys.platform == "darwin" else ru * 1024)
    return max(0, hwm * 1024 - _baseline[0])


def digest(paths: Sequence[Path]) -> dict[str, str]:
    out = {}
    for p in paths:
        files = sorted(x for x in p.rglob("*") if x.is_file()) if p.is_dir() else [p]
        for f in files:
            out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def invoke_case(runner, args: Sequence[object], inputs: Sequence[Path], outputs: Sequence[Path],
                label: str = "") -> tuple[int, str]:
    """Run ``surg ARGS``; check the refusal rules (see the module docstring). Returns (exit code, stderr)."""
    before = digest(inputs)
    r = runner.invoke(app, [str(a) for a in args])
    where = f"{label or ' '.join(map(str, args))}\n--- stderr:\n{r.stderr}"
    assert r.exception is None or isinstance(r.exception, SystemExit), f"{where}\nescaped: {r.exception!r}"
    assert r.exit_code in (0, 1, 2), f"exit {r.exit_code}: {where}"
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert not RAW.search(r.stderr), f"raw exception text: {where}"
    assert all(ln.startswith("surg: ") or ln.startswith("Try 'surg ") for ln in lines), f"foreign line: {where}"
    if r.exit_code != 0:
        errors = [ln for ln in lines if ln.startswith("surg: error: ")]
        assert len(errors) == 1, f"expected one error line: {where}"
        for o in outputs:
            assert not o.exists(), f"{o} written by a failed run: {where}"
            assert not list(o.parent.glob(f".{o.name}.*")), f"temporary file left: {where}"
    assert digest(inputs) == before, f"an input changed: {where}"
    assert peak_rss() < MAX_RSS, f"peak RSS {peak_rss() / 2**20:.0f} MiB: {where}"
    return r.exit_code, r.stderr


def run_case(runner, args: Sequence[object], inputs: Sequence[Path], outputs: Sequence[Path],
             label: str = "") -> int:
    """Run ``surg ARGS``; check the refusal rules (see the module docstring). Returns the exit code."""
    return invoke_case(runner, args, inputs, outputs, label)[0]


def run_ingest(src: Path, out: Path, *extra: str, must_fail: bool = False) -> tuple[int, str]:
    """``surg ingest SRC -o OUT [EXTRA]`` under :func:`invoke_case`'s rules; returns (exit code, stderr).

    Exit 0 (a flip inside a number is still a valid recording) must leave the table, which is removed
    for the next case; ``must_fail`` demands a refusal.
    """
    code, err = invoke_case(SurgRunner(), ["ingest", src, "-o", out, *extra], [src], [out])
    if must_fail:
        assert code in (1, 2), f"expected a refusal, got exit {code}:\n{err}"
    elif code == 0:
        assert out.is_file(), f"exit 0 without {out}:\n{err}"
        out.unlink()
    return code, err


# --- byte-level mutations ------------------------------------------------------

def flip(data: bytes, rng: random.Random, n: int = 1) -> bytes:
    b = bytearray(data)
    for _ in range(n):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def truncate(data: bytes, rng: random.Random) -> bytes:
    return data[:rng.randrange(len(data))]


def splice(data: bytes, rng: random.Random) -> bytes:
    """Insert a random run of bytes (or a copy of another part of the file) somewhere."""
    i = rng.randrange(len(data) + 1)
    if rng.random() < 0.5:
        j = rng.randrange(len(data))
        piece = data[j:j + rng.randrange(1, 64)]
    else:
        piece = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
    return data[:i] + piece + data[i:]


def zero_run(data: bytes, rng: random.Random) -> bytes:
    i = rng.randrange(len(data))
    n = rng.randrange(1, 256)
    return data[:i] + bytes(min(n, len(data) - i)) + data[i + n:]


def ff_run(data: bytes, rng: random.Random) -> bytes:
    """Overwrite a run with 0xFF: lengths and counts read from it become huge."""
    i = rng.randrange(len(data))
    n = rng.randrange(1, 12)
    return data[:i] + b"\xff" * min(n, len(data) - i) + data[i + n:]


MUTATIONS = (flip, truncate, splice, zero_run, ff_run)


def mutants(data: bytes, seed: int, count: int) -> list[tuple[str, bytes]]:
    """``count`` damaged copies of ``data``, reproducible from ``seed``."""
    rng = random.Random(seed)
    out = [("empty", b"")]
    for k in range(count - 1):
        m = MUTATIONS[k % len(MUTATIONS)]
        out.append((f"{m.__name__}#{k}", m(data, rng)))
    return out


#: Tokens that are not numbers (or not plausible ones) in a text format.
BAD_TOKENS = ("nan", "inf", "-inf", "1e308", "-1e308", "1e999", "0.0_1", "1_000", "", " ", "x", "0x10", "1e",
              "--1", "1..2", "١٢", "NaN", "Infinity", "9" * 400, "1,5", '"', "\x00", "\udcff")


# --- image headers ---------------------------------------------------------------

def png_header(width: int, height: int, color: int = 0) -> bytes:
    """A PNG whose IHDR says ``width`` × ``height`` and whose pixel data is a few bytes: decoding it would
    allocate the whole image before finding the data short."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, color, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + \
        chunk(b"IEND", b"")


def jpeg_with_size(data: bytes, width: int, height: int) -> bytes:
    """``data`` (a JPEG) with its frame header's size replaced."""
    b = bytearray(data)
    i = 2
    while i < len(b) - 9:
        marker, seg = b[i + 1], struct.unpack(">H", b[i + 2:i + 4])[0]
        if marker in (0xC0, 0xC1, 0xC2):
            b[i + 5:i + 9] = struct.pack(">HH", height, width)
            return bytes(b)
        i += 2 + seg
    raise AssertionError("no SOF marker")
