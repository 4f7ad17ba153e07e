"""Settings of the learner (:func:`vision_artic.learning.learn.learn`) and of its error
bars (:mod:`vision_artic.learning.uncertainty`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Integral
from typing import ClassVar

from vision_artic.core.params import (
    BOOL,
    INT,
    NON_NEGATIVE_INT,
    POSITIVE_INT,
    Options,
    Satisfies,
    Validated,
)
from vision_artic.core.pose_errors import PoseErrorModel
from vision_artic.core.selection_config import SelectionConfig

#: Bootstrap replicates of a learn by default (``--uncertainty-boot``; 0: none).
DEFAULT_N_BOOT = 12


@dataclass
class UncertaintyConfig(Validated):
    """Settings of the parameter uncertainty.

    Attributes
    ----------
    n_boot : int
        Bootstrap replicates per link (0: no uncertainty computed).
    seed : int
        Seed of the resampling.
    max_blocks : int or None
        Cut the fit poses into at most this many blocks (longer blocks than twice the
        autocorrelation time where that gives more), so that tracker errors drifting
        slowly over the motion vary between half-samples; None: the autocorrelation
        time alone.
    tracker : PoseErrorModel or None
        The tracking's setting, for the systematic term of tracked poses' error bars
        (:mod:`vision_artic.learning.bias_model`); None (tracks not from the tracker):
        none.
    """

    n_boot: int = DEFAULT_N_BOOT
    seed: int = 0
    max_blocks: int | None = None
    tracker: PoseErrorModel | None = None

    _parameter_constraints: ClassVar = {
        "n_boot": [Satisfies(lambda v: isinstance(v, Integral) and not isinstance(v, bool)
                             and (v == 0 or v >= 2), "0 (off) or an integer >= 2")],
        "seed": [INT], "max_blocks": [None, POSITIVE_INT],
        "tracker": [None, Satisfies(lambda v: isinstance(v, PoseErrorModel),
                                    "a PoseErrorModel")],
    }


@dataclass
class LearnConfig(Validated):
    """Settings of :func:`learn`.

    Attributes
    ----------
    selection : SelectionConfig
        The per-pair model selection (likelihood, cross-validation, candidates).
    min_common_frames : int
        Fewest frames two parts must share to be a candidate pair; 0 (default) means
        ``max(4, 2 * folds)`` (each training fold then holds at least 2 observations).
    n_jobs : int or None
        Processes for the pairs (forked on Linux, else joblib's loky; -1 = every CPU;
        each worker's BLAS on one thread); 1 runs them in this process; None (default)
        picks :func:`~vision_artic.learning.pairs.auto_n_jobs`. Also the loop search's
        forked workers (:func:`vision_artic.learning.structure.select_structure`; None:
        min(2, CPUs)).
    progress : bool or None
        Show a tqdm bar over pairs on stderr; None: only when stderr is a terminal.
    structure : {"graph", "tree"}
        ``"graph"`` (default): the whole-graph search that finds closed chains
        (:func:`vision_artic.learning.structure.select_structure`); ``"tree"``: the
        minimum spanning tree alone.
    uncertainty : UncertaintyConfig
        The links' error bars (:mod:`vision_artic.learning.uncertainty`; ``n_boot=0``:
        none).
    """

    selection: SelectionConfig = field(default_factory=SelectionConfig)
    min_common_frames: int = 0
    n_jobs: int | None = None
    progress: bool | None = None
    structure: str = "graph"
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)

    _parameter_constraints: ClassVar = {
        "min_common_frames": [NON_NEGATIVE_INT],
        "n_jobs": [None, Satisfies(lambda v: isinstance(v, Integral) and not isinstance(v, bool)
                                   and v != 0, "a non-zero integer (-1: every CPU)")],
        "progress": [None, BOOL], "structure": [Options(("graph", "tree"))],
    }

    def needed_frames(self) -> int:
        """The effective ``min_common_frames``."""
        return self.min_common_frames or max(4, 2 * self.selection.folds)
