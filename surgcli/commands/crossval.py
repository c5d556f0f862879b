"""``surg crossval``: train one segmenter per fold and score it on the fold's test demos."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from surgcli.commands._common import check_outputs, fail, handle_errors
from surgcli.commands._scale import jobs_option
from surgcli.commands._training import (
    arch_option,
    channels_option,
    class_weight_option,
    decoder_option,
    features_option,
    members_option,
    rate_hz_option,
    refit_option,
    seed_option,
    train_params,
    training_progress,
)


@handle_errors
def crossval_cli(
    demos: Annotated[str, typer.Argument(
        metavar="DEMOS.parquet", help="Demonstrations table (.parquet) with a gesture column.")],
    splits: Annotated[str, typer.Option("--splits", metavar="SPLITS.parquet", help="Splits table (surg splits).")],
    output: Annotated[str, typer.Option(
        "-o", "--output", metavar="REPORT.json", help="Report (.json, or - for stdout).")] = "-",
    segments: Annotated[str | None, typer.Option(
        "--segments", metavar="SEGMENTS.parquet", help="Labels from this segments table instead.")] = None,
    corrections: Annotated[str | None, typer.Option(
        "--corrections", metavar="PATCH", help="Apply a bundled label patch: jigsaws-v1.")] = None,
    fold: Annotated[list[int], typer.Option(
        "--fold", metavar="FOLD", help="Run only this fold (repeat for several).")] = [],  # noqa: B006 (Typer copies the default, it is never mutated)
    features: Annotated[str, features_option()] = "psm",
    arch: Annotated[str, arch_option()] = "mstcn",
    epochs: Annotated[int | None, typer.Option("--epochs", metavar="N", help="Maximum epochs per fold [40].")] = None,
    rate_hz: Annotated[float | None, rate_hz_option()] = None,
    channels: Annotated[int | None, channels_option()] = None,
    seed: Annotated[int | None, seed_option()] = None,
    class_weight: Annotated[float | None, class_weight_option()] = None,
    refit: Annotated[bool, refit_option()] = True,
    members: Annotated[int | None, members_option()] = None,
    decoder: Annotated[str | None, decoder_option()] = None,
    jobs: Annotated[int, jobs_option("networks (every member of every fold)")] = 1,
) -> None:
    """Cross-validate: accuracy, edit, F1@10/25/50 per fold and mean ± sd, per-trial averaged and pooled."""
    from surgcli.commands._domains import DOMAINS
    from surgcli.segmentation.files import crossval_file

    check_outputs([demos, splits, segments], {"-o": output})
    for k in fold:  # a list option: each value against the domain of --fold
        if not DOMAINS["fold"].contains(k):
            raise fail(f"--fold: expected {DOMAINS['fold'].describe()}, got {k}", 2)
    params = train_params(features=features, arch=arch, epochs=epochs, rate_hz=rate_hz, channels=channels,
                          seed=seed, class_weight=class_weight, refit=refit, members=members, decoder=decoder)
    def on_fold(k: int, f: dict) -> None:
        s = f["scores"]["per_trial"]
        sys.stderr.write(f"surg: fold {k} ({f['group']}): " + ", ".join(f"{m} {s[m]:.1f}" for m in s)
                         + f"; best epoch {', '.join(str(m['best_epoch']) for m in f.get('members') or [f])}, "
                         f"{f['seconds']} s\n")

    with training_progress("crossval", params.epochs, jobs) as (run, bar):
        rep = crossval_file(demos, splits, output, segments=segments, corrections=corrections, params=params,
                            folds=fold or None, on_fold=on_fold, execution=run,
                            on_epoch=bar and (lambda k, e, loss, v, stage: bar(e, loss, v, k, stage)))
    metrics = ("accuracy", "edit", "f1@10", "f1@25", "f1@50")
    rows = [[str(f["group"] or f["fold"]), *(f"{f['scores']['per_trial'][m]:.1f}" for m in metrics)]
            for f in rep["folds"]]
    ms = rep["mean_sd"]["per_trial"]
    rows.append(["mean ± sd", *(f"{ms[m]['mean']:.1f} ± {ms[m]['sd']:.1f}" for m in metrics)])
    ov = rep["overall"]
    rows.append(["all trials", *(f"{ov['per_trial'][m]:.1f}" for m in metrics)])
    rows.append(["pooled", *(f"{ov['pooled'][m]:.1f}" for m in metrics)])
    err = sys.stderr
    err.write(f"crossval, labels: {rep['corrections_used']}; per trial unless marked pooled; {rep['seconds']} s\n")
    for r in [["fold", *metrics], *rows]:
        err.write("\t".join(f"{v:<10}" for v in r).rstrip() + "\n")
