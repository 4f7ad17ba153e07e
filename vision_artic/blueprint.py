"""The layout stored in every recording, so that a user who opens it sees everything.

Left: the 3D scene (camera frustum with the video, marker and part poses with their
trails, the link models) above the candidate-cost plots. Right: the camera image with
the detections, the candidate-link graph and the chosen kinematic tree side by side,
and the markdown summary of the model.
"""

from __future__ import annotations

import rerun.blueprint as rrb


def blueprint(*, has_camera: bool = True, has_model: bool = True) -> rrb.Blueprint:
    """The default blueprint of a vision-artic recording.

    Parameters
    ----------
    has_camera : bool, default=True
        Add the 2D camera view (``camera/image``: video and detections).
    has_model : bool, default=True
        Add the graph, cost-plot and summary views.
    """
    scene = rrb.Spatial3DView(origin="/", contents=["/camera/**", "/model/**"],
                              name="3D scene")
    left: list = [scene]
    right: list = []
    if has_camera:
        right.append(rrb.Spatial2DView(origin="/camera/image", name="Camera"))
    if has_model:
        left.append(rrb.TimeSeriesView(origin="/plots/cost", name="Candidate model costs"))
        right.append(rrb.Horizontal(
            rrb.GraphView(origin="/graph/candidates", name="Candidate links"),
            rrb.GraphView(origin="/graph/tree", name="Kinematic tree"),
        ))
        right.append(rrb.TextDocumentView(origin="/summary", name="Model"))
    left_c = rrb.Vertical(*left, row_shares=[3, 1][: len(left)])
    if not right:
        return rrb.Blueprint(left_c, collapse_panels=False)
    right_c = rrb.Vertical(*right)
    return rrb.Blueprint(rrb.Horizontal(left_c, right_c, column_shares=[3, 2]),
                         collapse_panels=False)
