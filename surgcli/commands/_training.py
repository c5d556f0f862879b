"""Options and the epoch progress bar shared by ``surg train-segmenter`` and ``surg crossval``."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

import typer


def features_option() -> Any:
    return typer.Option("--features", metavar="psm|psm+mtm",
                        help="Feature set: psm (both PSMs) or psm+mtm (PSMs and MTMs).")


def arch_option() -> Any:
    return typer.Option("--arch", metavar="mstcn|bigru", help="Network: mstcn (multi-stage TCN) or bigru.")


def rate_hz_option() -> Any:
    return typer.Option("--rate-hz", metavar="HZ", help="Internal rate of the network, Hz [5].")


def channels_option() -> Any:
    return typer.Option("--channels", metavar="N", help="mstcn: channels per layer [32].")


def seed_option() -> Any:
    return typer.Option("--seed", metavar="N", help="Random seed [0].")


def class_weight_option() -> Any:
    return typer.Option("--class-weight", metavar="P", help="Class weights (N / (C n_c))^P in the loss, so rarer "
                        "gestures weigh more; 0: plain cross entropy [0].")


def refit_option() -> Any:
    return typer.Option("--refit/--no-refit", help="After early stopping, train again from the start on all the "
                        "training demos (validation user included) for the best epoch's number of epochs; an ensemble "
                        "(--members above 1) needs it [refit].")


def members_option() -> Any:
    return typer.Option("--members", metavar="N", help="Networks in the model, trained from seeds SEED, SEED+1 … "
                        "(each with its own validation user); their probabilities are averaged [3].")


def decoder_option() -> Any:
    return typer.Option("--decoder", metavar="argmax|viterbi", help="Labels from the probabilities: argmax (each "
                        "step its most probable gesture) or viterbi (the most probable gesture sequence under the "
                        "transitions counted on the training labels), stored in the model [viterbi].")


def train_params(**given: Any) -> Any:
    """TrainParams from the options that were given (None: the default)."""
    from surgcli.segmentation.learn import TrainParams

    return TrainParams(**{k: v for k, v in given.items() if v is not None})


@contextlib.contextmanager
def epoch_progress(description: str, epochs: int) -> Iterator[Callable[..., None]]:
    """Yield ``on_epoch(epoch, loss, val[, fold[, stage]])``: a bar of epoch and loss on stderr (a terminal only).

    ``stage`` (``refit``, ``member 2/3`` …) is shown before the epoch; a new stage restarts the
    bar and clears the validation score (a refit has none).
    """
    if not sys.stderr.isatty():
        yield lambda *a: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   transient=True, console=Console(stderr=True))
    task = bar.add_task(description, total=epochs)
    state: dict[str, Any] = {"val": None, "run": None}

    def update(epoch: int, loss: float, val: float | None, fold: int | None = None, stage: str = "") -> None:
        if state["run"] != (fold, stage):
            state.update(val=None, run=(fold, stage))
        if val is not None:
            state["val"] = val
        v = f" val {state['val']:.1f}" if state["val"] is not None else ""
        f = f"fold {fold} " if fold is not None else ""
        st = f"{stage} " if stage else ""
        bar.update(task, completed=epoch, description=f"{description} {f}{st}epoch {epoch} loss {loss:.3f}{v}")

    bar.start()
    try:
        yield update
    finally:
        bar.stop()


@contextlib.contextmanager
def training_progress(description: str, epochs: int, jobs: int) -> Iterator[tuple[Any, Callable[..., None] | None]]:
    """Yield ``(execution, on_epoch)`` for ``--jobs``: with ``jobs`` 1 the epoch bar of :func:`epoch_progress`
    (``execution`` None), else worker processes with a bar over finished networks (``on_epoch`` None)."""
    if jobs != 1:
        from surgcli.commands._scale import execution

        with execution(f"{description}: networks", jobs) as run:
            yield run, None
    else:
        with epoch_progress(description, epochs) as update:
            yield None, update
