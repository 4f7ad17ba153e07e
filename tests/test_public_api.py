"""The package's public API: one import, resolved lazily."""

from __future__ import annotations

import subprocess
import sys

import pytest

import vision_artic


def test_every_public_name_resolves_to_its_defining_module():
    for name, module in vision_artic._API.items():
        obj = getattr(vision_artic, name)
        assert getattr(obj, "__module__", module).startswith(module.rsplit(".", 1)[0]), name
    assert set(vision_artic._API) <= set(vision_artic.__all__)


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_thing"):
        vision_artic.no_such_thing  # noqa: B018


def test_importing_the_package_does_not_import_the_stages():
    code = ("import sys, vision_artic; "
            "print(sorted(m for m in sys.modules if m.startswith('vision_artic.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert "vision_artic.learning" not in out and "vision_artic.tracking" not in out


def test_readme_example_through_one_import(tmp_path, rng):
    """Learn a door from a tracks file written with the same API (README's example)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    n = 120
    angle = np.linspace(0.0, 1.2, n)
    hinge = np.array([0.4, 0.0, 1.0])
    body_p = np.tile([0.0, 0.0, 1.0], (n, 1))
    door_p = hinge + np.c_[-0.3 * np.cos(angle), np.zeros(n), 0.3 * np.sin(angle)]
    door_q = Rotation.from_rotvec(np.c_[np.zeros(n), angle, np.zeros(n)]).as_quat()
    tracks = vision_artic.Tracks(
        frame=np.r_[np.arange(n), np.arange(n)], time=np.r_[np.arange(n), np.arange(n)] / 30,
        marker=np.r_[np.zeros(n), np.ones(n)],
        position=np.r_[body_p, door_p] + rng.normal(0, 1e-3, (2 * n, 3)),
        quat_xyzw=np.r_[np.tile([0, 0, 0, 1.0], (n, 1)), door_q])
    path = tmp_path / "tracks.csv"
    vision_artic.write_tracks(path, tracks)
    _, parts = vision_artic.build_parts(vision_artic.read_tracks(path))
    model = vision_artic.learn(parts, vision_artic.LearnConfig(progress=False))
    assert [lk.type for lk in model.links] == ["rotational"]
    q, root_T_part = model.sample_configurations(5, random_state=0)
    assert root_T_part[model.links[0].child].shape == (5, 4, 4)
    assert model.dof == 1 and not model.links[0].loop
    urdf = tmp_path / "object.urdf"
    vision_artic.write_urdf(urdf, vision_artic.urdf_model(model, "object"))
    assert 'type="revolute"' in urdf.read_text()
