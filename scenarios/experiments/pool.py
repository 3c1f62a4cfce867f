"""Runs of an experiment in a pool of fresh processes, with a progress bar on stderr."""
from __future__ import annotations

import multiprocessing
import sys
from typing import Any, Callable


def run_pool(work: Callable[[dict], Any], jobs: list[dict], processes: int) -> list[Any]:
    """`work(job)` for each job in `processes` spawned workers; the results in job order."""
    results = []
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        for n, result in enumerate(pool.imap(work, jobs), 1):
            results.append(result)
            print(f"\r[{'#' * (20 * n // len(jobs)):<20}] {n}/{len(jobs)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    return results
