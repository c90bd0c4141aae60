"""Running a campaign's runs on Dask, writing each row as it finishes.

The engine knows nothing of scenarios: it sends each pending :class:`RunSpec` with the run
function to the cluster, appends each finished row to the :class:`SummaryStore`, and shows a
progress bar with the runs done, the runs failed and the estimated time left. The run function
(with whatever it carries, e.g. the FMUs as bytes) is one task of the graph that every run depends
on, not scattered data: a worker that dies takes no copy the cluster cannot make again, the
scheduler recomputes it on the next worker. Nothing is passed through the file system, so workers
may be on other machines.

What is written, when a worker dies: the run it was executing is sent again to another (or the
restarted) worker, as Dask does, until it has killed ``distributed.scheduler.allowed-failures``
+ 1 workers (3 + 1 by default). Dask then gives up, with ``KilledWorker``, on every task that
worker held, also a run that was only queued beside the one that killed it; so such a run is
sent once more, as a task of its own, and only a run that kills its workers again is written as
``failed`` with Dask's ``KilledWorker``. A run whose task ends for any other reason of the cluster
(cancelled, the scheduler gone) never ran to its end: it is not written, and the next call runs it.
"""

from __future__ import annotations

import logging
import sys
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from pan_fmu.campaign.sampling import RunSpec
from pan_fmu.campaign.store import SummaryStore
from pan_fmu.campaign.task import RunFunction, error_text, execute
from pan_fmu.extras import progress_bar, require

#: environment of local workers: one BLAS thread each, the cluster gives the parallelism
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextmanager
def dask_client(workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """Yield a :class:`distributed.Client`: to ``scheduler``, or to a new ``LocalCluster``.

    Parameters
    ----------
    workers : int
        Worker processes of the local cluster (one thread each); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing scheduler, e.g. ``tcp://10.0.0.5:8786``.

    Raises
    ------
    ValueError
        If ``workers`` < 1.
    MissingExtra
        Without Dask (the ``campaign`` extra).
    """
    require("distributed", "pan-fmu campaign")
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    if workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    # one task at a time per worker: a worker that dies takes only its own run with it. Dask's
    # own log lines, errors included, are silenced: the campaign reports the failure of every
    # run itself (its summary row), and a worker busy with a run when the cluster closes after
    # Ctrl-C would print the traceback of its lost heartbeat. The dashboard gets a free port
    # (":0"): distributed takes None as its default 8787, and warns when another cluster has it
    with (dask.config.set({"distributed.scheduler.worker-saturation": 1.0}),
          LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                       dashboard_address=":0", silence_logs=logging.CRITICAL,
                       env=WORKER_ENV) as cluster,
          Client(cluster) as client):
        yield client


def _killer_row(spec: RunSpec, exc: BaseException) -> dict[str, Any]:
    """The row of a run that killed every worker it was sent to (Dask's ``KilledWorker``)."""
    return {**spec.parameters(), "status": "failed", "error": error_text(exc), "wall_s": ""}


def _carry(run: RunFunction) -> RunFunction:
    """The run function as a task's result (recomputed by the scheduler if its copies are lost)."""
    return run


def run_pending(client: Any, specs: Sequence[RunSpec], run: RunFunction, store: SummaryStore,
                progress: bool = True) -> int:
    """Run every spec not yet in ``store`` on ``client``'s cluster; return how many failed.

    Parameters
    ----------
    client : distributed.Client
    specs : sequence of RunSpec
        The whole campaign; those already in ``store`` are skipped.
    run : callable
        The run function (picklable), sent once to every worker.
    store : SummaryStore
        Receives one row per run, in order of completion.
    progress : bool
        Show the progress bar on stderr.

    Returns
    -------
    int
        Runs of this call whose status is not ``ok``. Runs that were not written (see the
        module docstring) are those of ``specs`` still missing from ``store.done``.
    """
    require("distributed", "pan-fmu campaign")
    import dask
    from distributed import KilledWorker, as_completed

    pending = [s for s in specs if s.run_id not in store.done]
    failed_before = sum(r["status"] != "ok" for r in store.done.values())
    bar = progress_bar(total=len(specs), initial=len(specs) - len(pending), unit="run",
                       desc="campaign", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    bar.set_postfix(failed=failed_before)
    failed = 0
    if pending:
        batch = uuid.uuid4().hex[:8]  # keys unique on a scheduler shared by several campaigns
        # the run function carries the scenario's archive, FMUs and all (about 10 MB): sent
        # once, on purpose (see the module's docstring), not a graph to warn about
        with dask.config.set({"distributed.admin.large-graph-warning-threshold": "256MB"}):
            run_future = client.submit(_carry, run, key=f"pan-fmu-runner-{batch}", pure=False)
        futures = client.map(execute, pending, run=run_future, pure=False,
                             key=[f"pan-fmu-run-{s.run_id}-{batch}" for s in pending])
        spec_of = dict(zip(futures, pending, strict=True))
        sent_again: set[str] = set()
        completed = as_completed(futures)
        for future in completed:
            spec = spec_of.pop(future)
            try:
                row = future.result()
            except KilledWorker as exc:
                if spec.run_id not in sent_again:  # perhaps only beside the run that killed it
                    sent_again.add(spec.run_id)
                    again = client.submit(execute, spec, run=run_future, pure=False,
                                          key=f"pan-fmu-run-{spec.run_id}-{batch}-again")
                    spec_of[again] = spec
                    completed.add(again)
                    future.release()
                    continue
                row = _killer_row(spec, exc)
            except Exception:  # noqa: BLE001 - the cluster lost a run it never ran to its end
                future.release()
                continue
            future.release()
            store.append(row)
            failed += row["status"] != "ok"
            bar.update(1)
            bar.set_postfix(failed=failed_before + failed)
    bar.close()
    return failed
