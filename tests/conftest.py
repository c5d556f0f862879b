"""Shared fixtures: where the real data lives, and a CLI runner."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

REPO = Path(__file__).resolve().parents[1]

# Nothing in the suite may depend on wall time (issue 13): on a loaded 2-core machine a property
# example or a Dask connection can take many times as long as on a quiet one.
# * hypothesis: no per-example deadline, no "too slow" health check; in CI the examples are derandomised
#   so that a run is reproducible (a failure is the code's, not the draw's);
# * Dask: connect and TCP timeouts of minutes, inherited by the worker processes through the environment.
settings.register_profile("surg", deadline=None, suppress_health_check=[HealthCheck.too_slow],
                          derandomize=bool(os.environ.get("CI")), print_blob=True)
settings.load_profile("surg")
for _key in ("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "DASK_DISTRIBUTED__COMM__TIMEOUTS__TCP"):
    os.environ.setdefault(_key, "300s")


def _shared_data() -> Path:
    env = os.environ.get("SURG_SHARED_DATA")
    if env:
        return Path(env)
    for base in (REPO.parent, REPO.parent.parent):
        p = base / "shared" / "data"
        if p.is_dir():
            return p
    return REPO.parent / "shared" / "data"


SHARED = _shared_data()


def need_shared(path: Path) -> Path:
    """``path`` under ../shared/data: skip with a reason where it is absent, fail in CI.

    The one rule for every real-data file a test uses (CI sets SURG_REQUIRE_SHARED_DATA).
    """
    if not path.exists():
        if os.environ.get("SURG_REQUIRE_SHARED_DATA"):
            pytest.fail(f"{path} is absent, and SURG_REQUIRE_SHARED_DATA is set (CI)")
        pytest.skip(f"{path} is absent (a fresh clone); CI provides it")
    return path


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (real recordings); tests using it skip where it is absent."""
    if not SHARED.is_dir():
        if os.environ.get("SURG_REQUIRE_SHARED_DATA"):
            pytest.fail(f"real data folder {SHARED} is absent, and SURG_REQUIRE_SHARED_DATA is set (CI)")
        pytest.skip(f"real data folder {SHARED} is absent (a fresh clone); CI provides it")
    return SHARED


@pytest.fixture(scope="session")
def jigsaws_root(shared_data: Path) -> Path:
    return need_shared(shared_data / "jigsaws")


@pytest.fixture()
def runner():
    from tests.helpers import SurgRunner

    return SurgRunner()


@pytest.fixture(scope="session")
def sample_data() -> Path:
    return REPO / "sample_data"


@pytest.fixture(scope="module")
def cluster():
    """Scheduler address of a two-worker local Dask cluster (one per test module)."""
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed "
                                      "(optional extra surgcli[dask])")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as c:
        yield c.scheduler_address


def readme_commands(heading: str) -> list[str]:
    """The commands of the first ``sh`` block after ``heading`` in README.md.

    Continuation lines are joined; blank lines and ``  # …`` comments are dropped.
    """
    text = (REPO / "README.md").read_text()
    block = text[text.index(heading):].split("```sh\n", 1)[1].split("```", 1)[0]
    cmds, cur = [], ""
    for line in block.splitlines():
        line = line.split("  #", 1)[0].rstrip()
        if not line:
            continue
        cur += line.rstrip("\\").strip() + " "
        if not line.endswith("\\"):
            cmds.append(cur.strip())
            cur = ""
    return cmds
