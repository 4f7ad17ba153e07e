"""Reports in a person's units (vision_artic.report): ranges in degrees and mm/cm from
each family's ``latent_units`` alone, LLE/GP ranges in what it moves (through its
forward poses), each part's markers, pruned candidates saying what they could not beat,
and evaluate's typed rows with its JSON unchanged."""

from __future__ import annotations

import json
from typing import ClassVar

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic import sim
from vision_artic.cli.main import main
from vision_artic.core.candidates import CandidateResult
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.link_model import LinkModel
from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import make_transforms
from vision_artic.io.model_file import write_model
from vision_artic.io.tracks import write_tracks
from vision_artic.learning.evaluate import LinkEvaluation, evaluate_tracks
from vision_artic.learning.learn import learn_tracks
from vision_artic.learning.models import LINK_MODELS
from vision_artic.learning.models.lle_gp import LleGpLink
from vision_artic.learning.models.prismatic import PrismaticLink
from vision_artic.learning.models.rotational import RotationalLink
from vision_artic.report import (
    candidates_text,
    evaluation_table,
    length_text,
    model_markdown,
    model_text,
    motion_extents,
    motion_text,
)

FAST = LearnConfig(selection=SelectionConfig(repeats=1, max_dof=1), progress=False)


def test_every_family_states_its_latent_units():
    for name, family in LINK_MODELS.items():
        units = family.latent_units
        assert isinstance(units, tuple) and all(u in ("rad", "m", "") for u in units), name
        assert units or max(family.dofs) == 0, name


def test_lengths_and_angles():
    assert length_text(0.0041) == "4.1 mm" and length_text(0.041) == "41 mm"
    assert length_text(0.412) == "41.2 cm" and length_text(1.1) == "110 cm"
    door = RotationalLink()
    door.latent_range_ = np.radians([[0.0, 69.8]])
    assert motion_text(door) == "turns 0.0° to 69.8°"
    drawer = PrismaticLink()
    drawer.latent_range_ = np.array([[0.0, 0.412]])
    assert motion_text(drawer) == "slides 0.0 to 41.2 cm"
    drawer.latent_range_ = np.array([[-0.002, 0.045]])
    assert motion_text(drawer) == "slides -2 to 45 mm"


class _Ball(LinkModel, register=False):
    """A family the report knows only by its class attributes (three angles)."""

    type_name = "test_ball"
    n_dof = 3
    dofs = (3,)
    latent_units: ClassVar[tuple[str, ...]] = ("rad",)


class _Table(LinkModel, register=False):
    """A family without latent units: slides x, y by q (metres) and turns by 0.1 q[0]."""

    type_name = "test_table"
    n_dof = 2
    dofs = (2,)
    latent_units: ClassVar[tuple[str, ...]] = ("",)

    def forward(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        rot = Rotation.from_euler("z", (0.1 * (q[:, 0] - 0.4) / 0.4 * np.pi / 1.8)[:, None])
        return make_transforms(rot, np.c_[q, np.zeros(len(q))])


def test_any_family_through_its_latent_units_alone():
    ball = _Ball()
    ball.latent_range_ = np.radians([[-10, 10], [0, 20], [-5, 0]])
    assert motion_text(ball) == ("turns -10.0° to 10.0° x 0.0° to 20.0° x -5.0° to 0.0°")
    table = _Table()
    table.latent_range_ = np.array([[0.0, 0.8], [0.0, 1.1]])
    # turns -10° .. 10° over x (0.1 * pi / 1.8 rad at either end)
    assert motion_text(table) == "slides 80.0 cm x 110 cm, turns ±10.0°"


def test_lle_gp_range_in_what_it_moves():
    """A table slid over the floor 80 cm x 110 cm, turning ±5° as it goes: LLE/GP's
    latent has no unit; the report gives the extents and the turn of its forward poses."""
    rng = np.random.default_rng(0)
    n = 200
    x, y = rng.uniform(0, 0.8, n), rng.uniform(0, 1.1, n)
    yaw = 10 * (x / 0.8 - 0.5)
    T = make_transforms(Rotation.from_euler("z", yaw[:, None], degrees=True),
                        np.c_[x, y, 0 * x])
    T[:, :3, 3] += rng.normal(0, 0.002, (n, 3))
    with np.errstate(all="ignore"):
        model = LleGpLink(n_components=2).fit(T)
    text = motion_text(model, latents=model.project(T))
    slides, turns = text.split(", ")
    a, b = (float(v.split()[0]) for v in slides.removeprefix("slides ").split(" x "))
    assert 77 < a < 83 and 106 < b < 114, text       # cm
    assert 4.0 < float(turns.removeprefix("turns ±").rstrip("°")) < 6.0, text
    # over the latent range's grid, whose corners the observations never reached: larger
    grid = motion_text(model).split(", ")[0].removeprefix("slides ").split(" x ")
    assert float(grid[1].split()[0]) > b


def test_motion_extents_of_a_turned_rectangle():
    """The smallest box: a rectangle 80 cm x 60 cm covered unevenly and turned by 30
    degrees in its plane gives its sides, not its principal directions' extents."""
    rng = np.random.default_rng(1)
    u = np.r_[rng.uniform(0, 0.8, 300), rng.uniform(0, 0.1, 300)]
    v = np.r_[rng.uniform(0, 0.6, 300), rng.uniform(0, 0.6, 300)]
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    pts = np.c_[c * u - s * v, s * u + c * v, 0.001 * rng.standard_normal(600)]
    w, h, d = motion_extents(pts)
    assert w == pytest.approx(0.8, abs=0.01) and h == pytest.approx(0.6, abs=0.01)
    assert d < 0.01


def _door() -> RotationalLink:
    """A hinge about z at 30 cm, fitted, its range then set to 0..69.8 degrees."""
    q = np.radians(np.linspace(0, 60, 30))
    T = make_transforms(Rotation.from_rotvec(np.outer(q, [0, 0, 1])),
                        np.c_[0.3 * np.cos(q), 0.3 * np.sin(q), 0 * q])
    door = RotationalLink().fit(T)
    door.latent_range_ = np.radians([[0.0, 69.8]])
    return door


def _link(model, cost, cands):
    return Link(parent="p0", child="p1", model=model, cost=cost, error={}, candidates=cands,
                n=10, fit_poses=np.tile(np.eye(4), (10, 1, 1)))


def test_pruned_candidates_say_what_they_could_not_beat():
    door = _door()
    cands = [CandidateResult("rotational", 1, -8.6), CandidateResult("rigid", 0, 5.1),
             CandidateResult("lle_gp", 1, np.nan, pruned=True, bound=-2.0),
             CandidateResult("lle_gp", 2, np.nan, pruned=True, bound=-1.0)]
    text = candidates_text(_link(door, -8.6, cands))
    assert text == ("rotational -8.6, rigid 5.1; not fitted (cannot beat rotational -8.6): "
                    "lle_gp/1, lle_gp/2")
    model = KinematicModel(parts=["p0", "p1"], markers={"p0": list(range(0, 72, 4)),
                                                        "p1": [3]},
                           root="p0", links=[_link(door, -8.6, cands)])
    out = model_text(model)
    assert "p0  markers 0, 4, 8, 12, 16" in out and "(18)" in out and "p1  marker 3" in out
    assert "p0-p1 rotational: turns 0.0° to 69.8°" in out
    assert "lle_gp ?" not in out
    md = model_markdown(model)
    assert "| turns 0.0° to 69.8° |" in md and "not fitted (cannot beat rotational" in md


@pytest.fixture(scope="module")
def microwave_model():
    s = sim.simulate("microwave", n_frames=60, seed=3, noise=(0.002, 0.01))
    return s, learn_tracks(s.tracks, FAST)


def test_evaluate_typed_rows_and_json_unchanged(microwave_model, tmp_path, capsys):
    s, model = microwave_model
    (row,) = evaluate_tracks(model, s.tracks)
    assert isinstance(row, LinkEvaluation) and row.type == "rotational" and row.n == 60
    assert row.latent_range.shape == (1, 2)
    assert set(row.to_dict()) == {"parent", "child", "type", "loop", "n", "position_error",
                                  "orientation_error", "position_error_max",
                                  "orientation_error_max", "error_bars",
                                  "within_error_bars"}
    table = evaluation_table([row], model)
    assert "p0-p1 rotational: seen here turns" in table and "°" in table
    mp, tp = tmp_path / "m.json", tmp_path / "t.csv"
    write_model(mp, model)
    write_tracks(tp, s.tracks)
    assert main(["evaluate", str(mp), str(tp), "--json"]) == 0
    (jrow,) = json.loads(capsys.readouterr().out)["links"]
    flat = {k: v for k, v in row.to_dict().items() if k != "error_bars"}
    assert {k: v for k, v in jrow.items() if k != "error_bars"} == pytest.approx(flat)
    assert set(jrow["error_bars"]) == set(row.error_bars)
    assert main(["evaluate", str(mp), str(tp)]) == 0
    assert "seen here turns" in capsys.readouterr().out


def test_learn_prints_markers_and_degrees(microwave_model, tmp_path, capsys):
    s, _ = microwave_model
    tp = tmp_path / "t.csv"
    write_tracks(tp, s.tracks)
    assert main(["learn", str(tp), "-o", str(tmp_path / "m.json"), "--max-dof", "1",
                 "--repeats", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "p0  marker 0" in out and "p1  marker 1" in out
    (line,) = [s for s in out.splitlines() if s.startswith("p0-p1 rotational: turns")]
    assert "°" in line
