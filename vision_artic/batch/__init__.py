"""Batches of videos: one ``process`` per video on Dask (``vision-artic batch``).

``inputs`` turns the command's INPUTS (videos, folders, globs, list files) into
:class:`BatchJob` s with unique output names; ``task`` processes one video on a worker;
``record`` decides which videos are complete already (resuming); ``summary`` writes
``summary.csv`` and ``summary.md``; ``run`` drives it all on a LocalCluster or a cluster.
"""

from vision_artic.batch.inputs import BatchJob, collect_jobs, read_list_file
from vision_artic.batch.run import run_batch
from vision_artic.batch.summary import COLUMNS, STATUSES, SummaryRow, write_summary

__all__ = ["COLUMNS", "STATUSES", "BatchJob", "SummaryRow", "collect_jobs", "read_list_file",
           "run_batch", "write_summary"]
