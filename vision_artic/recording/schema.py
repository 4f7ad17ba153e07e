"""What a vision-artic recording holds and where: every entity path, timeline and custom
archetype name, shared by the writers and the reader.

Paths are written relative (``camera/markers``); rerun stores and reads them back
absolute (``/camera/markers``, see :func:`stored`).

Timelines
---------
``frame`` (sequence, the 0-based video frame) and ``time`` (duration, seconds from the
video's start: the tracks' ``time`` column, or the video's own frame timestamps).

Entity paths
------------
===================================  =================================================
``camera``                           ViewCoordinates RDF (static; only with a camera)
``camera/image``                     Pinhole (static), VideoStream: its codec (static)
                                     and one H.264 sample per video frame
``camera/image/detections``          LineStrips2D: each detected marker's quad, labelled
                                     with its id (and name), coloured by its part (every
                                     frame, empty when nothing was seen)
``camera/image/detections/corners``  Points2D: the four corners (corner 0 larger)
``camera/markers``                   ``vision_artic.TracksInfo`` (static): the CSV's
                                     column order (``columns``), ``position_only``,
                                     ``source``; with body names, ``named_markers`` and
                                     ``marker_names`` (parallel lists)
``camera/markers/<id>``              Transform3D ``cam_T_marker`` + TransformAxes3D +
                                     Points3D (group colour, label: id and name) in each
                                     frame the marker was seen; Clear in the first frame
                                     of each gap; and ``vision_artic.MarkerPose``: one
                                     float64 component per tracks-CSV column (``time``,
                                     ``tx``, ``ty``, ``tz``, ``qx``..``qw``, extras) so that
                                     the tracks read back exactly (Transform3D is float32)
``camera/trails/markers/<id>``       LineStrips3D: the last ``TRAIL_FRAMES`` positions
``camera/parts/<pid>``               Transform3D ``cam_T_part`` + axes + label (the
                                     ``camera`` part of a static camera: the identity)
``camera/trails/parts/<pid>``        LineStrips3D trail of the part (none for ``camera``)
``model``                            ``vision_artic.Model`` (static): ``json``, the final
                                     MODEL.json text
``model/links/<p>-<c>``              Transform3D ``cam_T_parent`` over the frames (the
                                     drawings below are in the parent part's frame)
``model/links/<p>-<c>/model/...``    ``ghosts``, ``ghost_origins``, ``path``, ``axis``,
                                     ``centre``, ``label``:
                                     the link model, logged at the frame of each model
                                     (growth) and cleared when a later model drops it
``graph/candidates``                 GraphNodes/GraphEdges: all part pairs, one label
                                     node per pair with the best type and cost
``graph/tree``                       GraphNodes/GraphEdges (directed): the chosen tree
``plots/cost/<p>-<c>/<type>``        Scalars: each candidate's cost at each model
``summary``                          TextDocument (markdown) of the current model
===================================  =================================================
"""

from __future__ import annotations

#: Application id of every recording.
APP_ID = "vision_artic"

#: Timelines: the video frame (sequence) and its time (duration, seconds).
FRAME_TIMELINE = "frame"
TIME_TIMELINE = "time"

CAMERA = "camera"
#: Pinhole and the video stream.
IMAGE = "camera/image"
DETECTIONS = "camera/image/detections"
DETECTION_CORNERS = "camera/image/detections/corners"
#: Tracks metadata (static); the markers' poses below it.
MARKERS = "camera/markers"
PARTS = "camera/parts"
MARKER_TRAILS = "camera/trails/markers"
PART_TRAILS = "camera/trails/parts"
#: The final model's JSON (static); the link drawings below it.
MODEL = "model"
LINKS = "model/links"
GRAPH_CANDIDATES = "graph/candidates"
GRAPH_TREE = "graph/tree"
COST_PLOTS = "plots/cost"
SUMMARY = "summary"

#: Archetype name of the exact (float64) marker-pose components at ``camera/markers/<id>``.
POSE_ARCHETYPE = "vision_artic.MarkerPose"
#: Archetype name of the static tracks metadata at ``camera/markers``.
TRACKS_INFO_ARCHETYPE = "vision_artic.TracksInfo"
#: Archetype name of the static model JSON at ``model``.
MODEL_ARCHETYPE = "vision_artic.Model"
#: Component of :data:`MODEL_ARCHETYPE` holding the MODEL.json text.
MODEL_JSON = "json"
#: Components of :data:`TRACKS_INFO_ARCHETYPE`.
INFO_COLUMNS = "columns"
INFO_POSITION_ONLY = "position_only"
INFO_SOURCE = "source"
INFO_NAMED_MARKERS = "named_markers"
INFO_MARKER_NAMES = "marker_names"


def stored(path: str) -> str:
    """``path`` as rerun stores it and the reader sees it: absolute (``/camera/markers``)."""
    return "/" + path.lstrip("/")


def component(archetype: str, name: str) -> str:
    """Column name of a component of a custom archetype, as read back
    (``vision_artic.Model:json``)."""
    return f"{archetype}:{name}"


def marker_path(marker: int) -> str:
    """``camera/markers/<id>``: a marker's pose."""
    return f"{MARKERS}/{int(marker)}"


def marker_trail_path(marker: int) -> str:
    return f"{MARKER_TRAILS}/{int(marker)}"


def part_path(part: str) -> str:
    """``camera/parts/<pid>``: a part's pose."""
    return f"{PARTS}/{part}"


def part_trail_path(part: str) -> str:
    return f"{PART_TRAILS}/{part}"


def link_path(link: str) -> str:
    """``model/links/<p>-<c>``: placed with the parent part's pose."""
    return f"{LINKS}/{link}"


def link_model_path(link: str) -> str:
    """``model/links/<p>-<c>/model``: the link model's drawings (parent frame)."""
    return f"{LINKS}/{link}/model"


def cost_path(link: str, kind: str) -> str:
    """``plots/cost/<p>-<c>/<kind>``: one candidate kind's cost over the models."""
    return f"{COST_PLOTS}/{link}/{kind}"


def marker_of_path(path: str) -> int | None:
    """The marker id of a stored ``/camera/markers/<id>`` path, else None."""
    prefix = stored(MARKERS) + "/"
    if not path.startswith(prefix):
        return None
    try:
        return int(path.removeprefix(prefix))
    except ValueError:
        return None
