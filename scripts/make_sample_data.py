"""Make ``sample_data/``: small, self-contained inputs with known ground truth.

Each module in ``scripts/sample/`` has ``make(out: Path) -> None`` and writes
its own sub-folder; this script runs them all, in name order, with a fixed seed.
Usage: ``python scripts/make_sample_data.py sample_data``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    here = Path(__file__).resolve().parent / "sample"
    for mod_path in sorted(here.glob("*.py")):
        if mod_path.name.startswith("_"):
            continue
        spec = importlib.util.spec_from_file_location(f"sample_{mod_path.stem}", mod_path)
        assert spec and spec.loader
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print(f"sample_data: {mod_path.stem}", file=sys.stderr)
        mod.make(out)


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "sample_data"))
