"""Every command's --help renders, and the command list is what the README tours."""

from __future__ import annotations

import typer

from surgcli.cli import app


def _all_commands() -> list[list[str]]:
    root = typer.main.get_command(app)
    out: list[list[str]] = [[]]

    def walk(group, prefix):
        for name, cmd in group.commands.items():
            out.append([*prefix, name])
            if hasattr(cmd, "commands"):
                walk(cmd, [*prefix, name])

    walk(root, [])
    return out


def test_every_help_renders(runner):
    cmds = _all_commands()
    assert len(cmds) > 10
    for args in cmds:
        r = runner.invoke(app, [*args, "--help"])
        assert r.exit_code == 0, (args, r.output[-500:])
        assert "Usage:" in r.output


def test_every_command_is_in_the_readme():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for args in _all_commands()[1:]:
        assert f"surg {' '.join(args)}" in readme, f"surg {' '.join(args)} is not in the README tour"


def test_tables_are_rich_on_a_terminal_and_tab_separated_otherwise(capsys, monkeypatch):
    import sys

    from surgcli.commands._common import print_table

    print_table("scores", ["metric", "value"], [["edit", 87.5], ["f1@10", 90.0]])
    assert capsys.readouterr().out == "# scores\nmetric\tvalue\nedit\t87.5\nf1@10\t90\n"
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    print_table("scores", ["metric", "value"], [["edit", 87.5], ["f1@10", 90.0]])
    out = capsys.readouterr().out
    assert "scores" in out and "edit" in out and "87.5" in out
    assert "\t" not in out and any(ch in out for ch in "┃│━─")  # a rich table, drawn with box characters
