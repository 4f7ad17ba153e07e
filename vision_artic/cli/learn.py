"""`vision-artic learn INPUT... -o MODEL.json [--rrd REC.rrd]`: pose tracks to a kinematic
model (a tracks CSV, TUM files or ROS bags)."""

from __future__ import annotations

import argparse
import logging
from typing import TYPE_CHECKING

from vision_artic.cli.convert import add_source_options, read_sources_from_args
from vision_artic.core.params import ParameterError
from vision_artic.errors import VisionArticError

if TYPE_CHECKING:
    from vision_artic.core.learn_config import LearnConfig

#: The option of each LearnConfig / SelectionConfig field the command line sets.
OPTION_OF = {"sigma_position": "--sigma-position", "sigma_orientation": "--sigma-orientation",
             "outlier_ratio": "--outlier-ratio", "likelihood": "--likelihood",
             "position_only": "--position-only", "folds": "--folds", "repeats": "--repeats",
             "seed": "--seed", "max_dof": "--max-dof", "n_jobs": "--jobs",
             "uncertainty_boot": "--uncertainty-boot"}
#: The SelectionConfig fields among them (the others are LearnConfig's).
SELECTION_FIELDS = ("sigma_position", "sigma_orientation", "outlier_ratio", "likelihood",
                    "folds", "repeats", "seed", "max_dof")


class LearnHelpFormatter(argparse.HelpFormatter):
    """Help that ends each selection option with its default, read from
    :class:`~vision_artic.core.selection_config.SelectionConfig` only when help is
    shown (the learner's modules take a second to import; the parser must not)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = super()._get_help_string(action)
        if action.dest in SELECTION_FIELDS:
            from vision_artic.core.learn_config import LearnConfig

            text = f"{text} (default {getattr(LearnConfig().selection, action.dest)})"
        return text


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn", help="pose tracks to a kinematic model (link models and tree)",
        formatter_class=LearnHelpFormatter,
        description="Learn a kinematic model (link models and their tree) from pose tracks: "
                    "a tracks CSV, or TUM trajectory files and ROS 1 / ROS 2 bags (one "
                    "body per file or topic, matched by timestamp). Markers that move "
                    "rigidly together become one part (a super-marker), every pair of "
                    "parts is scored by cross-validation, the minimum spanning tree (rooted at "
                    "the lowest marker's part, or 'camera' with --static-camera) is the "
                    "start of a search for loop-closing links (--structure).")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="one tracks CSV, or TUM files and ROS bags")
    p.add_argument("-o", "--output", metavar="MODEL.json", required=True,
                   help="model file to write (atomically)")
    p.add_argument("--rrd", metavar="REC.rrd", help="also write a rerun recording")
    p.add_argument("--no-grouping", action="store_true",
                   help="one part per marker (default: markers that move rigidly together "
                        "become one part, a super-marker)")
    add_static_camera_option(p)
    add_source_options(p)
    add_learn_options(p)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only on a terminal)")


def add_static_camera_option(p: argparse.ArgumentParser) -> None:
    """``--static-camera`` (shared with ``process``)."""
    p.add_argument("--static-camera", action="store_true",
                   help="the frame the poses are in (the camera; for tracks from elsewhere, "
                        "their fixed frame) stood still in the world: it becomes a part "
                        "'camera' without markers, the model's root, so one marker is enough")


def add_learn_options(p: argparse.ArgumentParser) -> None:
    """Likelihood and model-selection options (shared with ``process``).

    An option not given keeps the default of LearnConfig / SelectionConfig (shown in
    the help by :class:`LearnHelpFormatter`).
    """
    g = p.add_argument_group("likelihood")
    g.add_argument(OPTION_OF["sigma_position"], type=float, metavar="METRES",
                   help="position noise std. dev., metres")
    g.add_argument(OPTION_OF["sigma_orientation"], type=float, metavar="RADIANS",
                   help="orientation noise std. dev., radians")
    g.add_argument(OPTION_OF["outlier_ratio"], type=float, metavar="RATIO",
                   help="weight of the uniform outlier term, in [0, 1)")
    g.add_argument(OPTION_OF["likelihood"], metavar="METHOD",
                   help="max: the maximum approximation (Eq. 5); mc: Monte Carlo over the "
                        "latent range (Eq. 2)")
    g.add_argument(OPTION_OF["position_only"], action="store_true",
                   help="ignore orientations (also automatic without qx..qw columns)")
    s = p.add_argument_group("model selection")
    s.add_argument(OPTION_OF["folds"], type=int, help="K of the K-fold CV")
    s.add_argument(OPTION_OF["repeats"], type=int, help="CV repetitions")
    s.add_argument(OPTION_OF["seed"], type=int, help="seed of the folds")
    s.add_argument(OPTION_OF["max_dof"], type=int,
                   help="largest latent dimension of a candidate (default 3: up to a "
                        "ball joint)")
    s.add_argument("--structure", choices=("graph", "tree"), default="graph",
                   help="graph: the minimum spanning tree, then loop-closing links added "
                        "while the whole graph's held-out cost falls (closed chains, the "
                        "mechanism's DOF); tree: the minimum spanning tree alone "
                        "(default graph)")
    s.add_argument(OPTION_OF["uncertainty_boot"], type=int, metavar="N", default=None,
                   help="refits per link for its error bars (on half of its blocks of "
                        "consecutive poses; 0: none; more: steadier bars, slower; "
                        "default 12)")
    s.add_argument(OPTION_OF["n_jobs"], type=int, dest="n_jobs", metavar="N",
                   help="processes for the pairs (default: 2 when there are enough pairs "
                        "and poses for it to pay, else 1)")


def learn_config_from_args(args: argparse.Namespace) -> LearnConfig:
    """LearnConfig from the options of :func:`add_learn_options`, validated (errors
    name the option)."""
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.core.selection_config import SelectionConfig
    from vision_artic.learning.models import LINK_MODELS

    given = {f: getattr(args, f) for f in SELECTION_FIELDS if getattr(args, f) is not None}
    if args.position_only:
        given["position_only"] = True
    if "max_dof" in given:
        dofs = sorted({d for cls in LINK_MODELS.values() for d in cls.dofs})
        if given["max_dof"] not in dofs:
            raise VisionArticError(f"{OPTION_OF['max_dof']} must be one of "
                                   f"{', '.join(map(str, dofs))}, got {given['max_dof']}")
    config = LearnConfig(selection=SelectionConfig(**given), n_jobs=args.n_jobs,
                         progress=getattr(args, "progress", None),
                         structure=getattr(args, "structure", "graph"))
    if getattr(args, "uncertainty_boot", None) is not None:
        config.uncertainty.n_boot = args.uncertainty_boot
    try:
        config.validate()
    except ParameterError as exc:
        name = "uncertainty_boot" if exc.owner == "UncertaintyConfig" else exc.field
        if name not in OPTION_OF:
            raise
        raise VisionArticError(f"{OPTION_OF[name]} {exc.requirement}") from None
    return config


def run(args: argparse.Namespace) -> int:
    config = learn_config_from_args(args)
    from vision_artic.core.part_tracks import PartTracks
    from vision_artic.io.model_file import write_model
    from vision_artic.learning.learn import learn
    from vision_artic.learning.uncertainty_text import print_uncertainty
    from vision_artic.report import model_text

    tracks = read_sources_from_args(args, args.inputs, position_only=args.position_only)
    from vision_artic.checks import millimetre_problem

    if problem := millimetre_problem(tracks):
        raise VisionArticError(problem)
    if len(tracks) == 0:
        raise VisionArticError(f"{tracks.source}: no observations (only a header)")
    if len(tracks.markers) < 2 and not args.static_camera:
        raise VisionArticError(
            f"{tracks.source}: only one marker ({tracks.markers[0]}) in the tracks; a "
            "kinematic model needs at least two parts (if the poses' frame stood still, "
            "--static-camera makes it one)")
    if args.no_grouping:
        parts = PartTracks.from_tracks(tracks)
    else:
        from vision_artic.parts import build_parts

        parts = build_parts(tracks)[1].with_names(tracks.names)
        parts.source = tracks.source
    if args.static_camera:
        from vision_artic.checks import moving_camera_problem

        parts = parts.with_static_camera()
        if problem := moving_camera_problem(parts):
            logging.getLogger("vision_artic.checks").warning("%s: %s", tracks.source, problem)
    parts.check_learnable()
    model = learn(parts, config)
    write_model(args.output, model)
    if args.rrd:
        from vision_artic.recording.writer import write_learn_recording

        write_learn_recording(args.rrd, tracks, model, part_tracks=parts)
    print(model_text(model))
    print_uncertainty(model)
    print(f"wrote {args.output}")
    return 0
