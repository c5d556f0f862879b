"""The README's tour is true: every `surg` command in its shell blocks runs on sample_data/.

Commands run in order, in a scratch copy of the repository layout (sample_data/ linked,
out/ fresh), through the installed console script, as a user would type them.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    cmds: list[str] = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line.startswith("surg "):
                cmds.append(line)
    return cmds


def test_readme_has_a_tour():
    assert len(readme_commands()) >= 5


def test_readme_commands_run(tmp_path: Path, monkeypatch):
    """Plain commands run in-process through the Typer app (one import, fast); shell lines run in a shell."""
    from surgcli.cli import app
    from tests.helpers import SurgRunner

    (tmp_path / "sample_data").symlink_to(REPO / "sample_data")
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    runner = SurgRunner()
    for cmd in readme_commands():
        args = shlex.split(cmd)
        if any(tok in args for tok in ("|", ">", "&&", ";", "||")):
            r = subprocess.run(cmd, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True)
            assert r.returncode == 0, f"README command failed: {cmd}\n{r.stderr[-2000:]}"
        else:
            res = runner.invoke(app, args[1:])
            assert res.exit_code == 0, f"README command failed: {cmd}\n{res.output[-2000:]}"


def test_makefile_pipeline_example_runs(tmp_path: Path):
    """examples/pipeline.mk, shown in the README, builds every target on sample_data/."""
    surg = Path(sys.executable).parent / "surg"
    out = tmp_path / "pipe"
    r = subprocess.run(["make", "-s", "-f", str(REPO / "examples" / "pipeline.mk"), f"SURG={surg}",
                        f"DATA={REPO / 'sample_data' / 'jigsaws'}", f"OUT={out}"],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("demos.parquet", "gestures.parquet", "motion.parquet", "motion-vs-gestures.json",
                 "library.json", "rollout.parquet", "lerobot"):
        assert (out / name).exists(), name
    # a second run has nothing to do
    r2 = subprocess.run(["make", "--no-print-directory", "-f", str(REPO / "examples" / "pipeline.mk"),
                         f"SURG={surg}", f"DATA={REPO / 'sample_data' / 'jigsaws'}", f"OUT={out}"],
                        cwd=REPO, capture_output=True, text=True)
    assert r2.returncode == 0 and str(surg) not in r2.stdout, r2.stdout  # no command echoed: none ran
