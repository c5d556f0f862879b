"""``surg train-segmenter``: train a gesture segmentation model (needs ``surgcli[learn]``)."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from surgcli.commands._common import check_outputs, handle_errors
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
def train_segmenter_cli(
    demos: Annotated[str, typer.Argument(
        metavar="DEMOS.parquet", help="Demonstrations table (.parquet) with a gesture column, or see SEGMENTS.")],
    segments: Annotated[str | None, typer.Argument(
        metavar="SEGMENTS.parquet", help="Segments table whose labels to learn (default: the "
        "gesture column of DEMOS).")] = None,
    *,  # keyword-only from here: a required option may follow the optional SEGMENTS
    output: Annotated[str, typer.Option("-o", "--output", metavar="MODEL.npz", help="Model file (.npz).")],
    splits: Annotated[str | None, typer.Option(
        "--splits", metavar="SPLITS.parquet", help="Splits table (surg splits): train on one fold.")] = None,
    fold: Annotated[int | None, typer.Option(
        "--fold", metavar="FOLD", help="The fold of --splits whose training demos to use.")] = None,
    corrections: Annotated[str | None, typer.Option(
        "--corrections", metavar="PATCH", help="Apply a bundled label patch: jigsaws-v1 "
        "(the community list of JIGSAWS labelling mistakes).")] = None,
    features: Annotated[str, features_option()] = "psm",
    arch: Annotated[str, arch_option()] = "mstcn",
    epochs: Annotated[int | None, typer.Option("--epochs", metavar="N", help="Maximum epochs [40].")] = None,
    rate_hz: Annotated[float | None, rate_hz_option()] = None,
    channels: Annotated[int | None, channels_option()] = None,
    seed: Annotated[int | None, seed_option()] = None,
    class_weight: Annotated[float | None, class_weight_option()] = None,
    refit: Annotated[bool, refit_option()] = True,
    members: Annotated[int | None, members_option()] = None,
    decoder: Annotated[str | None, decoder_option()] = None,
    jobs: Annotated[int, jobs_option("the ensemble's networks")] = 1,
) -> None:
    """Learn gestures from labelled demonstrations; early stopping on a validation user of the training set."""
    from surgcli.segmentation.files import train_segmenter_file

    check_outputs([demos, segments, splits], {"-o": output})
    params = train_params(features=features, arch=arch, epochs=epochs, rate_hz=rate_hz, channels=channels,
                          seed=seed, class_weight=class_weight, refit=refit, members=members, decoder=decoder)
    with training_progress("train", params.epochs, jobs) as (run, bar):
        model = train_segmenter_file(demos, output, segments=segments, splits=splits, fold=fold,
                                     corrections=corrections, params=params, execution=run,
                                     on_epoch=bar and (lambda e, loss, v, stage: bar(e, loss, v, None, stage)))
    tr = model.header["training"]
    best = ", ".join(f"{m['best_epoch']} of {m['epochs_run']}" for m in tr.get("members") or [tr])
    what = f"{arch} ({len(model.networks)} networks)" if len(model.networks) > 1 else arch
    sys.stderr.write(f"surg: trained {what} on {len(tr['demos'])} demos ({len(model.classes)} classes), "
                     f"best epoch {best}, {tr['seconds']} s -> {output}\n")
