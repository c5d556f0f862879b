"""sample_data/ is what scripts/make_sample_data.py makes: small, deterministic, complete."""

from __future__ import annotations

import filecmp
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def test_sample_data_regenerates_identically(tmp_path: Path):
    out = tmp_path / "sd"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_sample_data.py"), str(out)],
                   check=True, capture_output=True)
    committed = REPO / "sample_data"
    assert _files(out) == _files(committed)
    differ = [f for f in sorted(_files(out)) if not filecmp.cmp(out / f, committed / f, shallow=False)]
    assert differ == [], f"sample_data is stale or not deterministic: {differ[:5]}"


def test_sample_data_is_small():
    size = sum(p.stat().st_size for p in (REPO / "sample_data").rglob("*") if p.is_file())
    assert size < 5_000_000, f"sample_data is {size / 1e6:.1f} MB"
