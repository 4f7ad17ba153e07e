"""The layout stored in every recording, so that a user who opens it sees everything.

Top row: the camera image with the detections (left) beside the 3D scene (camera frustum
with the video, marker and part poses with their trails, the link models), seen from
behind and above the camera and framing the object. Bottom row: the candidate-cost plots
(only when the costs change over the timeline), the candidate-link graph, the chosen
kinematic tree and the markdown summary of the model. The blueprint and
selection side panels start collapsed and the time panel shows only its playback bar, on
the ``frame`` timeline, so the views get the whole window.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun.blueprint as rrb

from vision_artic.recording.schema import (
    CAMERA,
    COST_PLOTS,
    FRAME_TIMELINE,
    GRAPH_CANDIDATES,
    GRAPH_TREE,
    IMAGE,
    MODEL,
    SUMMARY,
    stored,
)

#: The 3D view's eye stands this many times the object's size from its centre.
EYE_DISTANCE_PER_SIZE = 1.6
#: Smallest object size the eye frames, metres (a lone small marker).
MIN_SCENE_SIZE_M = 0.15


def scene_eye(points: np.ndarray) -> rrb.EyeControls3D | None:
    """A 3D-view eye that frames the object: looking at the middle of ``points`` from
    behind, above and right of the camera's side, at :data:`EYE_DISTANCE_PER_SIZE` times
    the object's size (so a door 3 m away fills the view as a drawer 50 cm away does).

    Parameters
    ----------
    points : (n, 3) array
        Positions in the camera frame (RDF: x right, y down, z forward; metres), e.g. all
        marker positions. Non-finite rows are ignored.

    Returns
    -------
    EyeControls3D or None
        None when no finite point lies in front of the camera (the viewer's default eye).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return None
    # the bulk of the points, so a much-seen static marker or a stray pose does not pull it
    lo, hi = np.percentile(p, [5, 95], axis=0)
    target = 0.5 * (lo + hi)
    dist = float(np.linalg.norm(target))
    if not np.isfinite(dist) or dist < 1e-6 or target[2] <= 0:
        return None
    size = max(float(np.linalg.norm(hi - lo)), MIN_SCENE_SIZE_M)
    # seen from behind (-z), above (-y) and right (+x) of the camera, as the camera sees it
    side = dist * np.array([0.35, -0.45, -0.4]) - target
    eye = target + EYE_DISTANCE_PER_SIZE * size * side / np.linalg.norm(side)
    return rrb.EyeControls3D(kind="Orbital", position=eye.tolist(), look_target=target.tolist(),
                             eye_up=[0.0, -1.0, 0.0])


def blueprint(*, has_camera: bool = True, has_model: bool = True,
              scene_points: np.ndarray | Sequence | None = None,
              cost_timeline: bool = True) -> rrb.Blueprint:
    """The default blueprint of a vision-artic recording.

    Parameters
    ----------
    has_camera : bool, default=True
        Add the 2D camera view (``camera/image``: video and detections).
    has_model : bool, default=True
        Add the graph, cost-plot and summary views.
    scene_points : (n, 3) array, optional
        Positions (camera frame, metres) the 3D view's eye looks at (see
        :func:`scene_eye`); the viewer's default eye without them.
    cost_timeline : bool, default=True
        The candidates' costs change over the timeline (growth steps, a live run): plot
        them; else (one model) the summary's table holds them and the graphs and summary
        get the room.
    """
    eye = scene_eye(np.asarray(scene_points)) if scene_points is not None else None
    scene = rrb.Spatial3DView(origin="/",
                              contents=[stored(CAMERA) + "/**", stored(MODEL) + "/**"],
                              name="3D scene", eye_controls=eye)
    top: list = []
    if has_camera:
        top.append(rrb.Spatial2DView(origin=stored(IMAGE), name="Camera"))
    top.append(scene)
    rows: list = [rrb.Horizontal(*top) if len(top) > 1 else top[0]]
    if has_model:
        views: list = [rrb.GraphView(origin=stored(GRAPH_CANDIDATES), name="Candidates"),
                       rrb.GraphView(origin=stored(GRAPH_TREE), name="Chosen tree"),
                       rrb.TextDocumentView(origin=stored(SUMMARY), name="Model")]
        shares = [1.6, 1.6, 3.8]
        if cost_timeline:
            views.insert(0, rrb.TimeSeriesView(origin=stored(COST_PLOTS),
                                               name="Candidate model costs",
                                               plot_legend=rrb.PlotLegend(corner="LeftTop")))
            shares = [2.4, 1.5, 1.5, 3.4]
        rows.append(rrb.Horizontal(*views, column_shares=shares))
    root = rrb.Vertical(*rows, row_shares=[5, 3]) if len(rows) > 1 else rows[0]
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=FRAME_TIMELINE),
    )
