"""Task functions for tests/test_sweep.py, importable by Dask worker processes."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from walkqp.studies.sweep import Task
from walkqp.studies.sweep_run import run_task

KILL_MARKER_ENV = "WALKQP_TEST_SWEEP_KILL_MARKER"


def kill_worker_once(task: Task) -> pd.DataFrame:
    """Run the task, except the first time any task runs: end this worker process mid-task.

    The marker file (path in the environment variable ``KILL_MARKER_ENV``) is
    created atomically (``O_EXCL``) by the one task that then kills its worker,
    as a lost machine would.
    """
    marker = Path(os.environ[KILL_MARKER_ENV])
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return run_task(task)
    os.write(fd, task.task_id.encode())
    os.close(fd)
    os._exit(17)
