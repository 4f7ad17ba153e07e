"""Every pair's model selection: the pairs of parts seen together, their relative poses
and their selections, in worker processes where that pays."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import numpy as np
from tqdm import tqdm

from vision_artic.core.candidates import CandidateResult, SelectionResult
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.learning.forking import fork_workers
from vision_artic.learning.models.selection import (
    finish_selection,
    score_candidates,
    select_model,
)
from vision_artic.learning.threads import single_blas_thread

logger = logging.getLogger(__name__)


#: ``n_jobs=None`` runs pairs in parallel from this many pairs and this many relative
#: poses over all pairs on: ``FORK_*`` with forked workers (:func:`fork_workers`), which
#: start with the parent's imports, ``PARALLEL_*`` with loky's, which import the package
#: first (the thresholds: benchmarks/learn_speed.py).
PARALLEL_MIN_PAIRS = 5
PARALLEL_MIN_POSES = 1200
FORK_MIN_PAIRS = 2
FORK_MIN_POSES = 600


def auto_n_jobs(n_pairs: int, n_poses: int) -> int:
    """Processes ``n_jobs=None`` uses: min(2, CPUs) for at least ``FORK_MIN_PAIRS`` pairs
    holding ``FORK_MIN_POSES`` relative poses together with forked workers (else
    ``PARALLEL_MIN_PAIRS`` and ``PARALLEL_MIN_POSES``), 1 below that."""
    min_pairs, min_poses = ((FORK_MIN_PAIRS, FORK_MIN_POSES) if fork_workers()
                            else (PARALLEL_MIN_PAIRS, PARALLEL_MIN_POSES))
    if n_pairs < min_pairs or n_poses < min_poses:
        return 1
    return max(1, min(2, os.cpu_count() or 1))


def _select_pair(T: np.ndarray, cfg: SelectionConfig) -> SelectionResult:
    with single_blas_thread():
        return select_model(T, cfg)


def _parametric_stage(T: np.ndarray, cfg: SelectionConfig) -> list[CandidateResult | None]:
    """A pair's parametric candidates (:func:`score_candidates`), in a worker."""
    with single_blas_thread():
        return score_candidates(T, cfg, nonparametric=False)


def _final_stage(T: np.ndarray, cfg: SelectionConfig, results: list[CandidateResult | None]
                 ) -> SelectionResult:
    """A pair's non-parametric candidates and its winner, given its parametric ones."""
    with single_blas_thread():
        return finish_selection(T, cfg, score_candidates(T, cfg, nonparametric=True,
                                                         results=results))


def _select_in_workers(Ts: list[np.ndarray], cfg: SelectionConfig, n_jobs: int,
                       bar: dict) -> list[SelectionResult]:
    """:func:`_select_pair` of every array of ``Ts`` in ``n_jobs`` worker processes
    (joblib's meaning: -1 = every CPU), results in the order of ``Ts``.

    Forked workers where :func:`fork_workers`, each pair in two tasks (its parametric
    candidates, then the non-parametric ones and the winner, queued behind the first
    tasks of the others as they finish: a pair's selection is mostly its LLE/GP
    candidate, so whole pairs would leave one worker with a pair more than the other);
    else loky's, each pair one task, each worker with one BLAS thread.
    """
    from joblib import effective_n_jobs
    n_workers = max(1, min(len(Ts), effective_n_jobs(n_jobs)))
    if fork_workers():
        out: list[SelectionResult | None] = [None] * len(Ts)
        with (ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork")) as pool,
              tqdm(total=len(Ts), **bar) as progress):
            pending = {pool.submit(_parametric_stage, T, cfg): (i, False)
                       for i, T in enumerate(Ts)}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i, final = pending.pop(fut)
                    if final:
                        out[i] = fut.result()
                        progress.update()
                    else:
                        pending[pool.submit(_final_stage, Ts[i], cfg, fut.result())] = (i, True)
        return out
    from joblib import Parallel, delayed, parallel_config
    with parallel_config(backend="loky", inner_max_num_threads=1):
        gen = Parallel(n_jobs=n_workers, return_as="generator")(
            delayed(_select_pair)(T, cfg) for T in Ts)
        return list(tqdm(gen, total=len(Ts), **bar))


def candidate_pairs(part_tracks: PartTracks, need: int
                    ) -> list[tuple[tuple[str, str], np.ndarray]]:
    """Pairs ``((i, j), i_T_j)`` of parts seen together in at least ``need`` frames, i
    before j, with their relative poses (m, 4, 4) in the common frames.

    Raises VisionArticError when the only two parts share fewer frames.
    """
    ids = list(part_tracks.ids)
    pairs, too_few = [], {}
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            frames, T = part_tracks.pair(ids[a], ids[b])
            if len(frames) >= need:
                pairs.append(((ids[a], ids[b]), T))
            else:
                too_few[(ids[a], ids[b])] = len(frames)
    if not pairs and len(ids) == 2:
        (i, j), n = next(iter(too_few.items()))
        raise VisionArticError(f"{part_tracks.source}: only {n} frames where {i} and {j} "
                               f"are both seen; need at least {need}")
    return pairs


def score_pairs(pairs: list[tuple[tuple[str, str], np.ndarray]], cfg: SelectionConfig, *,
                n_jobs: int | None = None, progress: bool = False
                ) -> dict[tuple[str, str], SelectionResult]:
    """The model selection of every pair, in the order of ``pairs``.

    ``n_jobs`` processes (None: :func:`auto_n_jobs`), the longest pairs first; a pair
    where no candidate could be fitted is logged as a warning (its ``best`` is None).
    """
    if n_jobs is None:
        n_jobs = auto_n_jobs(len(pairs), sum(len(T) for _, T in pairs))
    bar = dict(desc="pairs", unit="pair", disable=not progress, file=sys.stderr, leave=False)
    results: dict[tuple[str, str], SelectionResult] = {}
    if n_jobs != 1 and len(pairs) > 1:
        # longest pairs first, so no worker is left with a long one at the end
        order = sorted(range(len(pairs)), key=lambda i: -len(pairs[i][1]))
        out = _select_in_workers([pairs[i][1] for i in order], cfg, n_jobs, bar)
        by_key = {pairs[i][0]: r for i, r in zip(order, out, strict=True)}
        results = {key: by_key[key] for key, _ in pairs}
    else:
        for key, T in tqdm(pairs, **bar):
            results[key] = _select_pair(T, cfg)
    for key, r in results.items():
        if r.best is None:
            reasons = "; ".join(f"{c.type}/{c.dof}: {c.failed}" for c in r.candidates)
            logger.warning("pair %s-%s: no candidate could be fitted (%s)", *key, reasons)
    return results
