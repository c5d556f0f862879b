"""Checks the command tests share."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from typer.testing import CliRunner


class SurgRunner(CliRunner):
    """A CliRunner that runs ``surg ARGV`` as the console script does: on ``app_for(ARGV)``.

    Invoked with the whole :data:`surgcli.cli.app` and a list of arguments, it runs them on the app of
    that one command (``surgcli.cli.app_for``), which parses, fails and helps as the whole app
    (``tests/test_cli_app_for.py``) but does not build every other command first (~0.1 s an invocation).
    """

    def invoke(self, app: Any, args: str | Sequence[str] | None = None, *rest: Any, **kw: Any) -> Any:
        from surgcli.cli import app as whole
        from surgcli.cli import app_for

        if app is whole and args is not None and not isinstance(args, str):
            app = app_for([str(a) for a in args])
        return super().invoke(app, args, *rest, **kw)


def assert_one_error(result: Any, code: int, text: str = "", *, alone: bool = False) -> str:
    """``result`` exited ``code`` with exactly one ``surg: error:`` line holding ``text`` and no traceback;
    returns that line.

    ``result`` is a CliRunner result or a ``subprocess.CompletedProcess`` (text or bytes). With ``alone``
    the error is all of stderr (but the ``Try 'surg CMD -h' for help.`` line of a usage error).
    """
    err = result.stderr if hasattr(result, "stderr") else result.output
    err = err.decode(errors="replace") if isinstance(err, bytes) else err
    got = result.exit_code if hasattr(result, "exit_code") else result.returncode
    assert got == code, (got, err)
    lines = [ln for ln in err.splitlines() if ln.startswith("surg: error:")]
    assert len(lines) == 1 and text in lines[0], err
    assert "Traceback" not in err, err
    if alone:
        rest = [ln for ln in err.splitlines() if ln.strip() and ln != lines[0] and not ln.startswith("Try 'surg ")]
        assert not rest, err
    return lines[0]


class ProgressRecorder:
    """A :class:`surgcli.progress.Progress` that records ``(done, total)`` after every update."""

    def __init__(self) -> None:
        self.done = 0
        self.total: int | None = None
        self.description: str | None = None
        self.calls: list[tuple[int, int | None]] = []

    def update(self, *, total: int | None = None, advance: int = 0, description: str | None = None) -> None:
        if total is not None:
            self.total = total
        if description is not None:
            self.description = description
        self.done += advance
        self.calls.append((self.done, self.total))
