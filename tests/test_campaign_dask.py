"""Fault campaigns on a real Dask LocalCluster of two worker processes.

A small scalar campaign is run straight through; the same campaign is started as the
``pan-fmu campaign`` command, killed (SIGKILL, the whole process group, cluster included) once some
rows are written, and resumed: the summary and the report must be those of the straight run. A
run that raises on a worker, and a worker that dies, are recorded as failed, not lost.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import dask
import pytest
from distributed import LocalCluster

from pan_fmu.campaign.config import default_config
from pan_fmu.campaign.driver import run
from pan_fmu.campaign.runners import make_runner
from pan_fmu.campaign.sampling import RunSpec, draw_runs
from pan_fmu.campaign.store import SUMMARY
from pan_fmu.campaign.task import execute

RUNNER = "cosim"
CONFIG = dict(scenario="scalar", runs=5, seed=11, stop_time=10.0, allocators=("pan", "pinv"),
              runner=RUNNER, timeout=120.0)
ARGS = ["scalar", "--runs", "5", "--seed", "11", "--stop-time", "10", "--allocators",
        "pan,pinv", "--runner", RUNNER, "--timeout", "120"]


def _rows(out: Path) -> list[dict[str, str]]:
    """summary.csv sorted by run_id, without the wall time (the only column that may differ)."""
    with (out / SUMMARY).open(newline="") as fh:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]
    return sorted(rows, key=lambda r: r["run_id"])


#: ``pan-fmu campaign`` that, right after the ``after``-th row is durably written, sends SIGKILL
#: to its process group (the cluster included) or SIGINT to itself (the driver): a kill or a
#: Ctrl-C at a known point of the campaign, whatever the machine's load. SIGINT is sent again
#: after each later row, as a user presses Ctrl-C again: once in the whole suite's runs the
#: campaign ran to its end after the first one (not seen again in eight runs of this test)
SIGNALLED_CAMPAIGN = """
import os, signal, sys
from pan_fmu.campaign.store import SummaryStore
from pan_fmu.cli import main
after, signum = int(sys.argv[1]), getattr(signal, sys.argv[2])
append = SummaryStore.append
def append_then_signal(self, row):
    append(self, row)
    if len(self.done) == after and signum == signal.SIGKILL:
        os.killpg(0, signum)
    elif len(self.done) >= after and signum != signal.SIGKILL:
        os.kill(os.getpid(), signum)
SummaryStore.append = append_then_signal
sys.exit(main(sys.argv[3:]))
"""


def signalled_campaign(out: Path, log_path: Path, after: int, signum: str) -> int:
    """Run :data:`SIGNALLED_CAMPAIGN` in a session of its own; return its exit status."""
    cmd = [sys.executable, "-c", SIGNALLED_CAMPAIGN, str(after), signum, "campaign", *ARGS,
           "--workers", "2", "--out", str(out), "--no-progress"]
    with log_path.open("w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=log, start_new_session=True)
        try:
            return proc.wait(timeout=300)
        finally:
            if proc.poll() is None or signum == "SIGKILL":
                os.killpg(proc.pid, signal.SIGKILL)  # what is left of the cluster
                proc.wait()


def _kill_midway(out: Path, log_path: Path) -> int:
    """Start the campaign as ``pan-fmu campaign``, SIGKILL its process group (the cluster
    included) once three rows are written; return how many rows it left."""
    status = signalled_campaign(out, log_path, 3, "SIGKILL")
    assert status == -signal.SIGKILL, log_path.read_text()
    return len(_rows(out))


def _check_straight(out: Path, config) -> None:
    """The straight campaign: every run ok, in bounds, reported, and as the driver computes."""
    rows = _rows(out)
    assert [r["run_id"] for r in rows] == sorted(s.run_id for s in draw_runs(config))
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert all(float(r["violations"]) == 0 for r in rows)  # no command leaves its bounds
    report = (out / "report.md").read_text()
    assert "| runs | 5 | 5 |" in report and "pan-fmu run scalar --allocator" in report
    assert (out / "distributions.png").stat().st_size > 10_000
    spec = draw_runs(config)[3]  # a worker computes what the driver computes
    local = execute(spec, make_runner(config))
    remote = next(r for r in rows if r["run_id"] == spec.run_id)
    for name in make_runner(config).metric_names:
        assert float(remote[name]) == local[name], name


def test_campaign_on_two_workers_killed_midway_resumes_to_the_straight_run(tmp_path):
    """One test, so that pytest-xdist never runs the straight campaign twice."""
    config = default_config(**CONFIG)
    straight = tmp_path / "straight"
    result = run(config, straight, workers=2, progress=False)
    assert (result.total, result.ran, result.failed) == (10, 10, 0)
    _check_straight(straight, config)

    killed = tmp_path / "killed"
    done = _kill_midway(killed, tmp_path / "log")
    assert done == 3, (tmp_path / "log").read_text()
    result = run(config, killed, workers=2, progress=False)
    assert (result.total, result.ran, result.failed) == (10, 10 - done, 0)
    assert _rows(killed) == _rows(straight)
    assert (killed / "report.md").read_text() == (straight / "report.md").read_text()
    again = run(config, killed, workers=2, progress=False)
    assert again.ran == 0 and _rows(killed) == _rows(straight)

    interrupted = tmp_path / "interrupted"
    status = signalled_campaign(interrupted, tmp_path / "log", 2, "SIGINT")
    log = (tmp_path / "log").read_text()
    assert status == 130, log
    assert "interrupted; the finished runs are in" in log and "Traceback" not in log
    assert 2 <= len(_rows(interrupted)) < 10


@dataclass(frozen=True)
class Wrapped:
    """The campaign's runner (``inner``), with some runs changed by a subclass."""

    inner: object

    @property
    def metric_names(self):
        return self.inner.metric_names

    @property
    def headlines(self):
        return self.inner.headlines

    @property
    def system(self):
        return self.inner.system


@dataclass(frozen=True)
class FailingRunner(Wrapped):
    """The campaign's runner, but case ``case`` raises and case ``die`` kills its worker."""

    case: int
    die: int = -1

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        if spec.case == self.case:
            raise RuntimeError(f"injected failure in {spec.run_id}")
        if spec.case == self.die:
            os._exit(3)
        return self.inner(spec)


def test_a_run_that_raises_and_a_worker_that_dies_are_recorded(tmp_path):
    """On an existing cluster (``--scheduler``) whose scheduler gives up on a task at the first
    worker it kills, and sends each worker one task at a time."""
    config = default_config(**{**CONFIG, "runs": 4, "allocators": ("pinv",)})
    runner = FailingRunner(make_runner(config), case=1, die=2)
    settings = {"distributed.scheduler.allowed-failures": 0,
                "distributed.scheduler.worker-saturation": 1.0}
    with dask.config.set(settings), LocalCluster(n_workers=2, threads_per_worker=1,
                                                 dashboard_address=":0") as cluster:
        result = run(config, tmp_path, scheduler=cluster.scheduler_address, progress=False,
                     runner=runner)
    rows = {r["run_id"]: r for r in _rows(tmp_path)}
    outcome = {k: (r["status"], r["error"]) for k, r in rows.items()}
    assert result.failed == 2 and len(rows) == 4, outcome
    assert rows["00001-pinv"]["status"] == "failed"
    assert rows["00001-pinv"]["error"].startswith("RuntimeError: injected failure in 00001-pinv")
    assert rows["00002-pinv"]["status"] == "failed"
    assert "KilledWorker" in rows["00002-pinv"]["error"]
    assert rows["00000-pinv"]["status"] == rows["00003-pinv"]["status"] == "ok"
    report = (tmp_path / "report.md").read_text()
    assert "`00001-pinv` (failed): RuntimeError: injected failure" in report


@dataclass(frozen=True)
class KilledFromOutside(Wrapped):
    """The campaign's runner; the first attempt of run ``run_id`` writes its worker's pid to
    ``folder/pid`` and waits there for a SIGKILL sent from outside (by the test)."""

    run_id: str
    folder: str

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        marker = Path(self.folder) / "pid"
        if spec.run_id == self.run_id and not marker.exists():
            (Path(self.folder) / "pid.tmp").write_text(str(os.getpid()))
            os.replace(Path(self.folder) / "pid.tmp", marker)
            time.sleep(120.0)  # the test kills this process long before
        return self.inner(spec)


def _kill_when_marked(marker: Path) -> threading.Thread:
    """A thread that SIGKILLs the process whose pid appears in ``marker``."""

    def kill() -> None:
        deadline = time.monotonic() + 120.0
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        if marker.exists():
            os.kill(int(marker.read_text()), signal.SIGKILL)

    thread = threading.Thread(target=kill, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_a_worker_killed_from_outside_loses_no_run(tmp_path, workers):
    """Dask's default settings (the user's): the run whose worker is killed is run again on the
    restarted worker; every run of the campaign ends ok, none is written without having run."""
    config = default_config(**{**CONFIG, "runs": 3, "stop_time": 1.0})
    runner = KilledFromOutside(make_runner(config), "00001-pan", str(tmp_path))
    killer = _kill_when_marked(tmp_path / "pid")
    result = run(config, tmp_path / "out", workers=workers, progress=False, runner=runner)
    killer.join()
    rows = _rows(tmp_path / "out")
    outcome = {r["run_id"]: (r["status"], r["error"]) for r in rows}
    assert (tmp_path / "pid").exists()
    assert (result.total, result.ran, result.failed) == (6, 6, 0), outcome
    assert sorted(outcome) == sorted(s.run_id for s in draw_runs(config))
    assert all(status == "ok" for status, _ in outcome.values()), outcome


@dataclass(frozen=True)
class KillsItsWorker(Wrapped):
    """The campaign's runner, but run ``run_id`` SIGKILLs its own worker process each time."""

    run_id: str

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        if spec.run_id == self.run_id:
            os.kill(os.getpid(), signal.SIGKILL)
        return self.inner(spec)


@pytest.mark.slow
def test_a_run_that_kills_its_worker_is_the_only_failure(tmp_path):
    """Default settings, 2 workers: Dask retries the run on fresh workers, then gives up on it;
    that run alone is failed (KilledWorker), every other run is ok."""
    config = default_config(**{**CONFIG, "runs": 3, "stop_time": 1.0})
    runner = KillsItsWorker(make_runner(config), "00001-pinv")
    result = run(config, tmp_path, workers=2, progress=False, runner=runner)
    rows = {r["run_id"]: r for r in _rows(tmp_path)}
    outcome = {k: (r["status"], r["error"]) for k, r in rows.items()}
    assert (result.total, result.failed) == (6, 1), outcome
    assert rows["00001-pinv"]["status"] == "failed"
    assert "KilledWorker" in rows["00001-pinv"]["error"]
    assert all(r["status"] == "ok" for k, r in rows.items() if k != "00001-pinv"), outcome


@dataclass(frozen=True)
class CancelsItself(Wrapped):
    """The campaign's runner, but the first attempt of run ``run_id`` has the cluster cancel it
    (as when a scheduler forgets a task): it never runs to its end."""

    run_id: str
    folder: str

    def __call__(self, spec: RunSpec) -> dict[str, float]:
        from distributed import Future, get_client, get_worker

        marker = Path(self.folder) / "cancelled"
        if spec.run_id == self.run_id and not marker.exists():
            marker.write_text("")
            client = get_client()
            client.cancel([Future(get_worker().get_current_task(), client)], force=True)
            time.sleep(0.5)  # the campaign goes on without this run
        return self.inner(spec)


@pytest.mark.slow
def test_a_run_the_cluster_never_finished_is_not_written_and_a_resume_runs_it(tmp_path):
    config = default_config(**{**CONFIG, "runs": 2, "allocators": ("pinv",), "stop_time": 1.0})
    runner = CancelsItself(make_runner(config), "00000-pinv", str(tmp_path))
    first = run(config, tmp_path / "out", workers=2, progress=False, runner=runner)
    assert (first.total, first.ran, first.failed, first.missing) == (2, 2, 0, 1)
    assert [r["run_id"] for r in _rows(tmp_path / "out")] == ["00001-pinv"]
    assert "1 not run" in first.describe()
    again = run(config, tmp_path / "out", workers=1, progress=False, runner=runner)
    assert (again.ran, again.failed, again.missing) == (1, 0, 0)
    assert [r["status"] for r in _rows(tmp_path / "out")] == ["ok", "ok"]


def _edited(ssp: bytes) -> bytes:
    """The archive ``ssp`` with a comment added to its SSD: the same system, edited."""
    source, target = zipfile.ZipFile(io.BytesIO(ssp)), io.BytesIO()
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for info in source.infolist():
            data = source.read(info)
            zf.writestr(info, data + b"<!-- edited -->\n" if info.filename.endswith(".ssd")
                        else data)
    return target.getvalue()


def test_a_campaign_folder_is_bound_to_its_configuration_and_archive(tmp_path):
    """A rebuilt or edited .ssp, another seed, or rows without campaign.json: refused by name,
    nothing run, nothing mixed into the summary."""
    small = {**CONFIG, "runs": 1, "allocators": ("pinv",), "stop_time": 1.0}
    config, runner = default_config(**small), make_runner(default_config(**small))
    out = tmp_path / "out"
    assert run(config, out, workers=1, progress=False, runner=runner).ran == 1
    rows = _rows(out)
    rebuilt = replace(runner, ssp=_edited(runner.ssp))
    with pytest.raises(ValueError, match=r"system: 'sha256:[0-9a-f]{64}' there, 'sha256:"):
        run(config, out, workers=1, progress=False, runner=rebuilt)
    with pytest.raises(ValueError, match=r"configuration\.seed: 11 there, 12 here"):
        run(default_config(**{**small, "seed": 12}), out, workers=1, progress=False,
            runner=runner)
    (out / "campaign.json").unlink()
    with pytest.raises(ValueError, match="campaign.json is missing"):
        run(default_config(**{**small, "seed": 12}), out, workers=1, progress=False,
            runner=runner)
    assert _rows(out) == rows


def test_garbage_lines_in_the_summary_do_not_survive_a_resume(tmp_path):
    config = default_config(**{**CONFIG, "runs": 3, "allocators": ("pinv",), "stop_time": 1.0})
    run(config, tmp_path, workers=1, progress=False)
    straight = _rows(tmp_path)
    header, first, second, third = (tmp_path / SUMMARY).read_text().splitlines()
    tampered = second.replace(",ok,", ",okay,")
    edited = third.replace("pinv,scalar", "pinv,vessel")
    (tmp_path / SUMMARY).write_text("\n".join([header, first, "garbage", tampered, edited, ""]))
    again = run(config, tmp_path, workers=1, progress=False)
    assert (again.ran, again.failed, again.missing) == (2, 0, 0)
    assert _rows(tmp_path) == straight
    assert (tmp_path / SUMMARY).read_text().count("\n") == 4
