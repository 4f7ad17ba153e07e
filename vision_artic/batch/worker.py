"""Set-up of the LocalCluster's worker processes (a Dask preload module).

Ctrl-C at a terminal interrupts the whole process group: the command and its workers.
The workers leave it to the command, which cancels the batch, writes the summary and
closes the cluster (ending the workers); interrupted themselves they would print
tracebacks of their own.
"""

from __future__ import annotations

import signal


def dask_setup(worker: object) -> None:
    """Dask's preload hook, run in each worker process as it starts: ignore SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
