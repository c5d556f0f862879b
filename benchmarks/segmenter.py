"""Learned gesture segmenter: numpy inference speed on one core, side by side with PyTorch's forward pass.

    python benchmarks/segmenter.py [MODEL] [DEMOS.parquet]

MODEL defaults to the bundled jigsaws-suturing; DEMOS to the Suturing trials of ../shared/data/jigsaws-full
(ingested here), else sample_data/jigsaws. Prints frames/s of `surg segment --method model` as a user runs it,
of the numpy forward pass alone (one BLAS thread), of torch's (one thread, if installed), and their ratio.
The issue's target: >= 50 000 frames/s on one core.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_limits

from surgcli.ingest import ingest
from surgcli.segmentation import demo_slices
from surgcli.segmentation import features as feat
from surgcli.segmentation.model import load
from surgcli.tables import read_table, write_table

REPO = Path(__file__).resolve().parents[1]
FULL = next((b / "shared" / "data" / "jigsaws-full" / "Suturing" for b in (REPO.parent, REPO.parent.parent)
             if (b / "shared" / "data" / "jigsaws-full" / "Suturing").is_dir()), REPO / "missing")


def _demos(tmp: Path, given: str | None) -> Path:
    if given:
        return Path(given)
    src = FULL if FULL.is_dir() else REPO / "sample_data" / "jigsaws"
    files = sorted(p for p in src.rglob("kinematics/AllGestures/*.txt") if p.stat().st_size) if FULL.is_dir() \
        else [src]
    t = ingest(files)
    out = tmp / "demos.parquet"
    write_table(t.df, t.meta, out)
    return out


def _best(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    model_name = sys.argv[1] if len(sys.argv) > 1 else "jigsaws-suturing"
    model = load(model_name)
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        demos = _demos(tmp, sys.argv[2] if len(sys.argv) > 2 else None)
        df = read_table(demos).df
        xs = [feat.demo_features(df.iloc[a:b], model.arms) for _, a, b in demo_slices(df)]
        n = sum(len(x) for x in xs)
        with threadpool_limits(1):
            t_np = _best(lambda: [model.probabilities(x, 30.0) for x in xs])
        print(f"{n} frames in {len(xs)} demos; model {model_name} ({len(model.networks)} × "
              f"{model.header['arch']['name']}, {model.rate_hz:g} Hz internal)")
        print(f"numpy forward, 1 thread:        {n / t_np:12,.0f} frames/s")
        try:
            import torch

            from surgcli.segmentation.train import build
        except ImportError:
            torch = None  # type: ignore[assignment]
        if torch is not None:
            torch.set_num_threads(1)
            nets = []
            for w in model.networks:  # every member of an ensemble, as the numpy pass runs them all
                m = build(model.header["arch"], len(model.header["features"]["names"]), len(model.classes)).eval()
                m.load_state_dict({k: torch.from_numpy(v) for k, v in w.items()})
                nets.append(m)
            seqs = [torch.from_numpy(feat.pool(model.normalise(x), model.stride(30.0)))[None] for x in xs]

            def run_torch() -> None:
                with torch.no_grad():
                    for s in seqs:
                        sum(torch.softmax(m(s, torch.tensor([s.shape[1]]))[-1], -1) for m in nets)

            t_t = _best(run_torch)
            print(f"torch forward, 1 thread:        {n / t_t:12,.0f} frames/s   numpy/torch speed ratio "
                  f"{t_t / t_np:.2f}")
        out = tmp / "seg.parquet"

        one = {**os.environ, **{v: "1" for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}}

        def run_cli() -> None:  # one core: BLAS pinned to one thread
            subprocess.run([sys.executable, "-m", "surgcli", "segment", str(demos), "--method", "model", "--model",
                            model_name, "-o", str(out)], check=True, env=one)

        t_cli = _best(run_cli)
        print(f"surg segment --method model:    {n / t_cli:12,.0f} frames/s (whole command, best of 3, "
              f"{t_cli:.1f} s)")
        for what, t in (("forward pass", t_np), ("whole command", t_cli)):
            print(f"target >= 50,000 frames/s on one core, {what}: {'met' if n / t >= 50_000 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
