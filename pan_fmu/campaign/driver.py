"""The campaign's driver: draw the runs, run the pending ones on Dask, write the report."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pan_fmu.campaign.config import CampaignConfig
from pan_fmu.campaign.engine import dask_client, run_pending
from pan_fmu.campaign.report import write_report
from pan_fmu.campaign.runners import Runner, make_runner
from pan_fmu.campaign.sampling import draw_runs
from pan_fmu.campaign.store import SummaryStore, campaign_fingerprint


@dataclass(frozen=True)
class CampaignResult:
    """What a call of :func:`run` did.

    Attributes
    ----------
    total : int
        Runs of the campaign.
    ran : int
        Runs executed by this call (the others were already in ``summary.csv``).
    failed : int
        Runs of the whole campaign whose status is not ``ok``.
    missing : int
        Runs of the campaign not in ``summary.csv`` (the cluster lost them before they ran to
        their end); the same call again runs them.
    summary, report : Path
        ``summary.csv`` and ``report.md``.
    """

    total: int
    ran: int
    failed: int
    missing: int
    summary: Path
    report: Path

    def describe(self) -> str:
        """One line for the terminal."""
        missing = f", {self.missing} not run (run the same command again)" if self.missing else ""
        return (f"{self.total} runs ({self.ran} this time), {self.failed} failed{missing}: "
                f"{self.summary}, {self.report}")


def run(config: CampaignConfig, out: str | Path, workers: int = 2, scheduler: str | None = None,
        progress: bool = True, runner: Runner | None = None) -> CampaignResult:
    """Run (or resume) a campaign into ``out``.

    Parameters
    ----------
    config : CampaignConfig
    out : str or Path
        Output folder: ``summary.csv``, ``campaign.json``, ``report.md``, the figure.
    workers : int
        Processes of the local Dask cluster (ignored with ``scheduler``).
    scheduler : str, optional
        Address of an existing Dask scheduler.
    progress : bool
        Show the progress bar.
    runner : Runner, optional
        The run function and its metrics; default: the one ``config.runner`` names.

    Returns
    -------
    CampaignResult

    Raises
    ------
    ValueError
        If ``out`` holds another campaign (another configuration, or another system: for the
        co-simulation, an ``.ssp`` archive with another digest), or is a file.
    """
    out = Path(out)
    runner = make_runner(config) if runner is None else runner
    specs = draw_runs(config)
    fingerprint = campaign_fingerprint(config.to_dict(), runner.system)
    store = SummaryStore(out, fingerprint, runner.metric_names,
                         {s.run_id: s.parameters() for s in specs})
    pending = sum(s.run_id not in store.done for s in specs)
    if pending:
        with dask_client(workers, scheduler) as client:
            run_pending(client, specs, runner, store, progress)
    rows = [r for r in store.rows() if r["run_id"] in {s.run_id for s in specs}]
    rerun = {"stop_time": config.stop_time, "algorithm": config.algorithm,
             "adaptive": config.adaptive, "excitation": config.excitation,
             "estimator": config.estimator, "bias_frame": config.bias_frame}
    title = f"Fault campaign: {config.scenario}, {config.runs} cases x {len(config.allocators)} " \
            f"allocators (seed {config.seed}, runner {config.runner})"
    report = write_report(rows, runner.headlines, out, title, rerun)
    failed = sum(r["status"] != "ok" for r in rows)
    return CampaignResult(len(specs), pending, failed, len(specs) - len(rows), store.path, report)
