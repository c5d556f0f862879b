"""Train the bundled gesture segmenters (surgcli/models/jigsaws-<task>.npz), one per task of jigsaws-full.

    python scripts/train_bundled_models.py ../shared/data/jigsaws-full [--task Suturing] \
        [--scores Suturing=report.json ...] [--jobs 2]

Needs ``surgcli[learn]``. Each model is trained with the default TrainParams (and TASK_PARAMS) on every
labelled trial of its task (early stopping on one user's trials picks the number of epochs; the refit then trains on
every trial, that user's too, for that many epochs), and carries a model card: training data, terms of
use, protocol and, with ``--scores``, the LOUO cross-validated scores of a ``surg crossval`` report.
``--card-only`` rewrites the cards of existing models (from ``--scores``) without training.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from surgcli.ingest import ingest
from surgcli.parallel import Execution
from surgcli.segmentation.files import train_segmenter_file
from surgcli.segmentation.learn import TrainParams
from surgcli.segmentation.model import MODELS_DIR, load
from surgcli.tables import write_table

CITE = ("Y. Gao, S. S. Vedula, C. E. Reiley, N. Ahmidi, B. Varadarajan, H. C. Lin, L. Tao, L. Zappella, B. Bejar, "
        "D. D. Yuh, C. C. G. Chen, R. Vidal, S. Khudanpur and G. D. Hager, JHU-ISI Gesture and Skill Assessment "
        "Working Set (JIGSAWS): A Surgical Activity Dataset for Human Motion Modeling, M2CAI (MICCAI workshop), 2014")
TERMS = ("trained on JIGSAWS (JHU / Intuitive Surgical), distributed under its release terms: academic research "
         "use only, cite Gao et al. 2014; the model is derived from those data and is for research use")


#: Training settings per task beyond the defaults, chosen by LOUO (docs/segmentation.md): Suturing's
#: class-weighted loss scored better on all five metrics over seeds 0-2; Knot_Tying's scored worse.
TASK_PARAMS: dict[str, dict[str, Any]] = {"Suturing": {"class_weight": 0.5}}


def model_name(task: str) -> str:
    return "jigsaws-" + task.lower().replace("_", "-")


def _members(task: str) -> str:
    k = TrainParams(**TASK_PARAMS.get(task, {})).members
    return f"an ensemble of {k} networks (seeds 0-{k - 1}, each with its own validation user), each " if k > 1 else ""


def _labels(task: str) -> str:
    if TrainParams(**TASK_PARAMS.get(task, {})).decoder != "viterbi":
        return ""
    return ("; labels the Viterbi path of the ensemble's probabilities under the gesture transitions counted on "
            "the training labels")


def card(task: str, report: Path | None) -> dict[str, Any]:
    c: dict[str, Any] = {
         "data": f"JIGSAWS {task}: kinematics and transcriptions of the trials in jigsaws-full (subjects B-I "
                 "except F, withheld; release transcriptions, no corrections)",
         "terms": TERMS, "cite": CITE,
         "protocol": f"{_members(task)}trained on all labelled trials (early stopping on one user's trials "
                     "picks the number of epochs, then a refit on every trial for that many); scores from "
                     "leave-one-user-out cross-validation over the users present, kinematics only, "
                     "each trial cropped to its labelled range" + _labels(task)
                     + "".join(f"; {k} {v}" for k, v in TASK_PARAMS.get(task, {}).items())}
    if report is not None:
        rep = json.loads(report.read_text())
        c["crossval"] = {f"LOUO {conv}": {k: round(v, 1) for k, v in rep["overall"][conv].items()}
                         for conv in ("per_trial", "pooled")}
        c["crossval_report"] = {"splits_sha256": rep["splits_hash"], "folds": len(rep["folds"]),
                                "seconds": rep["seconds"]}
    return c


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path, help="jigsaws-full folder")
    ap.add_argument("--task", action="append", help="task folder(s) to train (default: every task present)")
    ap.add_argument("--scores", action="append", default=[], help="TASK=crossval report.json for the card")
    ap.add_argument("--card-only", action="store_true", help="rewrite the cards of the existing models")
    ap.add_argument("--out", type=Path, default=MODELS_DIR)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes over each model's networks")
    a = ap.parse_args(argv)
    scores = {k: Path(v) for k, v in (s.split("=", 1) for s in a.scores)}
    tasks = a.task or sorted(p.name for p in a.root.iterdir() if (p / "kinematics" / "AllGestures").is_dir())
    for task in tasks:
        out = a.out / f"{model_name(task)}.npz"
        if a.card_only:
            m = load(out)
            m.header["card"] = card(task, scores.get(task))
            m.save(out)
            print(f"{out}: card rewritten", file=sys.stderr)
            continue
        files = sorted(p for p in (a.root / task / "kinematics" / "AllGestures").glob("*.txt") if p.stat().st_size)
        with tempfile.TemporaryDirectory() as tmp:
            demos = Path(tmp) / "demos.parquet"
            t = ingest(files)
            write_table(t.df, t.meta, demos)
            m = train_segmenter_file(demos, out, card=card(task, scores.get(task)),
                                     params=TrainParams(**TASK_PARAMS.get(task, {})),
                                     execution=Execution(jobs=a.jobs))
        tr = m.header["training"]
        best = ", ".join(str(r["best_epoch"]) for r in tr.get("members") or [tr])
        print(f"{out}: {len(tr['demos'])} demos, {len(m.networks)} networks, best epoch {best}, {tr['seconds']} s, "
              f"{out.stat().st_size / 1e6:.2f} MB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
