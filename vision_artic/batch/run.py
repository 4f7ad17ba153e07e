"""Run a batch on Dask: one ``process`` per video, on a LocalCluster or a cluster.

The driver (this process) skips complete videos, submits the others (as many at a time as
the workers have threads, so that a worker that dies takes down only the video it was
running), rewrites the summary as each one finishes and turns every way a video can end
into its row: done, bad input (``error``), an internal error or a worker lost too often
(``failed``; the scheduler re-runs a video whose worker died, up to Dask's
``distributed.scheduler.allowed-failures`` times), or ``cancelled`` by Ctrl-C, which
cancels the rest and keeps what finished. A lost scheduler (``--scheduler`` pointing to
a process that died) ends the batch the same way, with :class:`SchedulerLost`: the
unfinished videos are ``cancelled`` in the summary and a rerun resumes.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import uuid
from pathlib import Path

from vision_artic.batch.inputs import BatchJob
from vision_artic.batch.record import cached_row, keep_earlier_folders, settings_of
from vision_artic.batch.summary import DONE, SummaryRow, write_summary
from vision_artic.batch.task import job_config, process_job
from vision_artic.core.process_config import ProcessConfig
from vision_artic.errors import VisionArticError, first_line
from vision_artic.progress import frame_bar

log = logging.getLogger(__name__)


class SchedulerLost(VisionArticError):
    """The Dask scheduler went away mid-batch; the summary says what finished."""


class _Lost(Exception):
    """A future cancelled because the client lost its scheduler."""


def run_batch(jobs: list[BatchJob], outdir: str | os.PathLike, config: ProcessConfig,
              calib: str | os.PathLike, *, workers: int | None = None,
              scheduler: str | None = None, memory_limit: str | float = "auto",
              progress: bool | None = None) -> list[SummaryRow]:
    """Process every job's video into ``outdir/<job.name>/`` (or the folder an earlier
    run into ``outdir`` gave it) and return the rows.

    Parameters
    ----------
    jobs : list of BatchJob
        The videos (see :func:`vision_artic.batch.inputs.collect_jobs`).
    outdir : path
        Receives one folder per video and ``summary.csv`` / ``summary.md``, rewritten
        (atomically) before the first video and after each one.
    config : ProcessConfig
        The settings of every video (a job's own list-file line replaces its part).
    calib : path
        The calibration of the videos whose line names none.
    workers : int or None
        Worker processes of the LocalCluster, one thread each (default: one per CPU, at
        most one per video to process); ignored with ``scheduler``.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``) to use instead of a
        LocalCluster; its workers must see the same paths.
    memory_limit : str or float
        Memory of each LocalCluster worker (Dask's: ``"4GB"``, bytes, or ``"auto"``, the
        machine's memory shared out); a worker above it is restarted and its video
        re-run, then reported.
    progress : bool or None
        A bar over the videos on stderr; None: only on a terminal.
    """
    config.validate()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    jobs = keep_earlier_folders(jobs, outdir)
    rows = [SummaryRow(j.video, name=j.name) for j in jobs]
    todo: list[tuple[int, BatchJob, ProcessConfig, str]] = []
    for i, job in enumerate(jobs):
        cfg = job_config(job, config)
        cal = str(Path(job.calib or calib).absolute())
        cached = cached_row(outdir / job.name, job.video, settings_of(cfg, cal))
        if cached is None:
            todo.append((i, job, cfg, cal))
        else:
            rows[i] = cached
    write_summary(outdir, rows)
    log.info("%d videos, %d complete already", len(jobs), len(jobs) - len(todo))
    if not todo:
        return rows

    from distributed import as_completed

    lost: BaseException | None = None
    try:
        with contextlib.ExitStack() as stack:
            stack.enter_context(_quiet_dask())
            bar = frame_bar("batch", len(jobs), progress, unit="video",
                            initial=len(jobs) - len(todo))
            if bar is not None:
                stack.callback(bar.close)
            try:
                client = _client(stack, scheduler,
                                 workers or min(os.cpu_count() or 1, len(todo)), memory_limit)
                run_id = uuid.uuid4().hex[:8]
                waiting = collections.deque(todo)
                index: dict = {}
                running = as_completed()

                def top_up() -> None:  # as many videos in flight as the workers have threads
                    while waiting and running.count() < max(1, sum(client.nthreads().values())):
                        i, job, cfg, cal = waiting.popleft()
                        fut = client.submit(process_job, job, str(outdir), cfg, cal,
                                            pure=False, key=f"process-{job.name}-{run_id}")
                        index[fut] = i
                        running.add(fut)

                top_up()
                for fut in running:
                    i = index[fut]
                    rows[i] = _row(fut, jobs[i])
                    write_summary(outdir, rows)
                    if bar is not None:
                        bar.set_postfix_str(f"{jobs[i].name}: {rows[i].status}")
                        bar.update()
                    top_up()
            except KeyboardInterrupt:  # closing the client and cluster cancels the rest
                _interrupted(rows, todo, outdir)
                write_summary(outdir, rows)
                raise
            except (_Lost, OSError, TimeoutError) as exc:  # OSError: distributed's comm errors
                lost = exc
    except (OSError, TimeoutError) as exc:  # closing a client whose scheduler is gone
        lost = lost or exc
    if lost is not None:
        if not logging.getLogger().isEnabledFor(logging.INFO):  # the client's last words,
            _silence_dask()  # logged after this, for good
        _interrupted(rows, todo, outdir, why="the Dask scheduler was lost before it finished")
        write_summary(outdir, rows)
        n_done = sum(r.status in DONE for r in rows)
        where = f"--scheduler {scheduler}" if scheduler else "the local Dask cluster"
        raise SchedulerLost(
            f"{where}: lost the scheduler ({first_line(lost)}); {n_done} of {len(rows)} "
            f"videos done, the others marked cancelled in {outdir / 'summary.csv'}; run the "
            "same command again to resume")
    return rows


def _interrupted(rows: list[SummaryRow], todo: list[tuple[int, BatchJob, ProcessConfig, str]],
                 outdir: Path, why: str = "interrupted before it finished") -> None:
    """Mark the unfinished rows ``cancelled`` (``why`` their error), but ``done`` those
    whose outputs were completed while the news was on its way."""
    for i, job, cfg, cal in todo:
        if rows[i].status != "pending":
            continue
        done = cached_row(outdir / job.name, job.video, settings_of(cfg, cal))
        if done is None:
            rows[i] = SummaryRow(job.video, "cancelled", error=why, name=job.name)
        else:
            done.status = "done"
            rows[i] = done


def _client(stack: contextlib.ExitStack, scheduler: str | None, workers: int,
            memory_limit: str | float):
    """A Dask client of the scheduler at ``scheduler``, or of a new LocalCluster of
    ``workers`` processes with one thread each; closed with ``stack``."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return stack.enter_context(Client(scheduler, timeout="10s"))
        except (OSError, TimeoutError, ValueError) as exc:  # unreachable, malformed
            raise VisionArticError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    cluster = stack.enter_context(LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, memory_limit=memory_limit,
        dashboard_address=":0", silence_logs=logging.ERROR,
        preload=["vision_artic.batch.worker"]))
    client = stack.enter_context(Client(cluster))
    log.info("Dask dashboard at %s", client.dashboard_link)
    return client


@contextlib.contextmanager
def _quiet_dask():
    """Dask's own log records (cluster start, worker restarts, its tracebacks of a lost
    scheduler) only with ``-v`` (when the root logger lets INFO records through): what
    happened to each video is in its row, a lost scheduler in one line."""
    saved = {}
    if not logging.getLogger().isEnabledFor(logging.INFO):
        saved = _silence_dask()
    try:
        yield
    finally:
        for name, level in saved.items():
            logging.getLogger(name).setLevel(level)


def _silence_dask() -> dict[str, int]:
    """Dask's loggers (``distributed`` and its children with levels of their own, e.g.
    ``distributed.client``) at CRITICAL; returns their levels before."""
    names = ["distributed", *(n for n in logging.root.manager.loggerDict
                              if n.startswith("distributed."))]
    saved = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    return saved


def _row(fut, job: BatchJob) -> SummaryRow:
    """The row of a finished future: its result, or why there is none."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    try:
        return fut.result()
    except CancelledError as exc:  # nobody else cancels: the scheduler went away
        raise _Lost(first_line(exc)) from None
    except KilledWorker:
        return SummaryRow(job.video, "failed", error="its worker died every time it was "
                          "run (killed, or over its memory limit)", name=job.name)
    except Exception as exc:  # a bug on this video: reported, the others go on
        log.error("%s: internal error", job.video, exc_info=exc)
        first = first_line(exc, "")
        return SummaryRow(job.video, "failed", name=job.name,
                          error=f"internal error: {type(exc).__name__}: {first}".rstrip(": "))
