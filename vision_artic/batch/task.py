"""One video of a batch, as a Dask task runs it on a worker."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from vision_artic.batch.inputs import BatchJob
from vision_artic.batch.record import settings_of, write_record
from vision_artic.batch.summary import SummaryRow
from vision_artic.core.process_config import ProcessConfig
from vision_artic.errors import VisionArticError, first_line


def job_config(job: BatchJob, config: ProcessConfig) -> ProcessConfig:
    """``config`` with the settings of the job's own list-file line, without progress
    bars and learning in the task's own process (a batch runs one video per core)."""
    track = config.track
    if job.marker_size_m is not None:
        track = dataclasses.replace(track, marker_size_m=job.marker_size_m)
    if job.marker_sizes is not None:
        track = dataclasses.replace(track, marker_sizes=dict(job.marker_sizes))
    if job.dictionary is not None:
        track = dataclasses.replace(track, dictionary=job.dictionary)
    n_jobs = 1 if config.learn.n_jobs is None else config.learn.n_jobs
    learn = dataclasses.replace(config.learn, n_jobs=n_jobs, progress=False)
    return dataclasses.replace(config, track=track, learn=learn, progress=False)


def process_job(job: BatchJob, outdir: str, config: ProcessConfig, calib: str) -> SummaryRow:
    """Process ``job``'s video into ``outdir/<job.name>/`` and write its record.

    ``config`` is already :func:`job_config`'s and ``calib`` the calibration file to use.
    Bad input (:class:`VisionArticError`) gives a row with status ``error`` and the
    message; anything else propagates (a bug: the batch reports it as ``failed``).
    OpenCV runs on one thread: the batch's parallelism is one video per worker thread.
    """
    import cv2

    from vision_artic.io.calibration import read_calibration
    from vision_artic.pipeline import process_video

    cv2.setNumThreads(1)
    folder = Path(outdir) / job.name
    t0 = time.perf_counter()
    try:
        intrinsics = read_calibration(calib)
        res = process_video(job.video, intrinsics, folder, config)
    except VisionArticError as exc:
        return SummaryRow(job.video, "error", seconds=round(time.perf_counter() - t0, 2),
                          error=first_line(exc),
                          name=job.name)
    row = SummaryRow.from_model(job.video, job.name, res.model, res.n_frames,
                                time.perf_counter() - t0)
    write_record(folder, row, settings_of(config, calib))
    return row
