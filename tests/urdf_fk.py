"""The URDF forward-kinematics check of test_urdf.py and test_process.py: a model exported
as URDF, read back with yourdfpy, gives the model's own part poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yourdfpy

from vision_artic.export.urdf_model import urdf_joint_values, urdf_model
from vision_artic.geometry import pose_errors
from vision_artic.io.urdf import write_urdf

MAX_POSITION_ERROR_M = 1e-4  # 0.1 mm
MAX_ORIENTATION_ERROR = np.radians(0.01)


def export_urdf(model, folder: Path, name: str = "object") -> tuple:
    """(UrdfModel of ``model``, the file ``folder/<name>.urdf`` written from it and
    yourdfpy's reading of that file, checked valid)."""
    urdf = urdf_model(model, name)
    path = folder / f"{name}.urdf"
    write_urdf(path, urdf)
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    assert robot.validate()
    return urdf, path, robot


def fk_errors(model, robot: yourdfpy.URDF, n: int = 20) -> np.ndarray:
    """Largest position [m] and orientation [rad] error (2,) of yourdfpy's root_T_part
    against the model's, over ``n`` sampled configurations (random_state 1; joint values
    from the model's latent values by urdf_joint_values)."""
    q, poses = model.sample_configurations(n, random_state=1)
    worst = np.zeros(2)
    for i in range(n):
        robot.update_cfg(urdf_joint_values(model, {c: v[i] for c, v in q.items()}))
        for part in model.parts:
            T = robot.get_transform(frame_to=part, frame_from=model.root)
            worst = np.maximum(worst, np.ravel(pose_errors(T[None], poses[part][i:i + 1])))
    return worst
