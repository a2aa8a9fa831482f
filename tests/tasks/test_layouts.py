"""S3, S21: layouts as data."""

import json

import numpy as np
import pytest

from tasks.layouts import (
    LAYOUT_DIR,
    LayoutError,
    available_layouts,
    check_layout,
    load_layout,
    read_layout_file,
)


def layout(name="shape_1"):
    return load_layout(name, 0.05, 0.01, 0.03)


def test_shape_1_centreline():
    lay = layout()
    assert lay.length == pytest.approx(0.7035)
    np.testing.assert_allclose(lay.entrance, [0, 0])
    np.testing.assert_allclose(lay.centreline, [[0, 0], [0, 0.2735], [0.15, 0.2735],
                                                [0.15, 0.5535]], atol=1e-12)
    np.testing.assert_allclose(lay.goal, [0.15, 0.5535])
    np.testing.assert_allclose(lay.turn_s, [0.2735, 0.4235])


def test_progress_and_entrance():
    lay = layout()
    assert lay.progress([0.003, 0.1]) == pytest.approx(0.1)
    assert lay.progress([0.07, 0.27]) == pytest.approx(0.2735 + 0.07)
    assert lay.progress([0.15, 0.6]) == pytest.approx(lay.length)
    assert lay.left_entrance([0.0, -0.001]) and not lay.left_entrance([0.0, 0.001])


@pytest.mark.parametrize("name", ["shape_1", "shape_2", "shape_3", "complex"])
def test_every_layout_builds_and_serialises(name):
    lay = layout(name)
    d = json.loads(json.dumps(lay.as_dict()))
    assert d["name"] == name and len(d["walls"]) >= 6
    pts = lay.offline_points(6)
    assert pts.shape == (6, 2)
    # Offline points and the centreline samples lie in the free channel: no wall within the
    # peg radius.
    for s in np.linspace(0.0, lay.length, 60).tolist() + [lay.progress(p) for p in pts]:
        p = lay.point_at(s)
        # "complex" has 13 mm wall stubs into the channel (the peg must step sideways past them,
        # a 37 mm gap for the 30 mm peg): on the centreline its clearance drops to 12 mm.
        assert _clearance(lay, p) > (0.0145 if name != "complex" else 0.0115), (name, p)


def _clearance(lay, p):
    best = np.inf
    for w in lay.walls:
        c, yaw = np.asarray(w.center), w.yaw
        R = np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
        local = np.abs(R @ (p - c)) - np.array([w.half_length, w.half_thickness])
        best = min(best, float(np.linalg.norm(np.maximum(local, 0.0))))
    return best


def test_chamfer_keeps_ball_path_open():
    lay = layout()
    # A 20 mm ball centre fits in the turn: somewhere on the diagonal 5.9-15.4 mm from the
    # centreline vertex towards the inner corner (docs/design.md B-CAL).
    v = lay.centreline[1]
    inward = np.array([1.0, -1.0]) / np.sqrt(2)
    assert _clearance(lay, v + 0.010 * inward) > 0.02
    # The square corner without chamfer is 35 mm away; the chamfer cuts it.
    assert _clearance(lay, v - 0.02 * inward) == 0.0  # inside the chamfer wall


def test_available_and_unknown():
    assert {"shape_1", "shape_2", "shape_3", "complex"} <= set(available_layouts())
    with pytest.raises(ValueError, match="unknown layout"):
        load_layout("nope", 0.05, 0.01, 0.03)


# ----------------------------------------------------------------------------- schema
def _spec(**changes):
    spec = json.loads((LAYOUT_DIR / "shape_1.json").read_text())
    spec.update(changes)
    return spec


def _check(spec):
    check_layout(spec, "shape_1", 0.05, 0.01, 0.03)


@pytest.mark.parametrize("name", available_layouts())
def test_every_layout_file_passes_the_schema(name):
    check_layout(read_layout_file(LAYOUT_DIR / f"{name}.json"), name, 0.05, 0.01, 0.03)


@pytest.mark.parametrize(
    "spec,words",
    [
        (_spec(segments=[{"straight": 0.2}, {"turn": "up"}, {"straight": 0.2}]), "turn='up'"),
        (_spec(segments=[{"straight": -0.2}]), "straight=-0.2"),
        (_spec(segments=[{"straight": 0.0}]), "straight=0.0"),
        (_spec(segments=[{"straight": 0.2}, {"turn": "left"}]), "last segment"),
        (_spec(segments=[{"straight": 0.2}, {"straight": 0.2}]), "alternate"),
        (_spec(segments=[]), "non-empty"),
        (_spec(goal=[0.0, 0.5]), "unknown key(s) 'goal'"),
        (_spec(name="shape_9"), "file's name"),
        (_spec(heading=[0.0, 0.0]), "heading"),
        (_spec(offline_points_s=[0.1, 2.0]), "outside the maze"),
        (_spec(extra_walls=[{"from": [0.0, 0.1], "to": [0.0, 0.1]}]), "extra_walls[0]"),
        # A wall across the channel end: the goal lies inside it.
        (_spec(extra_walls=[{"from": [0.12, 0.5535], "to": [0.18, 0.5535]}]),
         "goal [0.15, 0.5535] is not inside the maze"),
        # Two left turns bring the channel back behind the entrance: the goal is outside.
        (_spec(segments=[{"straight": 0.1}, {"turn": "left"}, {"straight": 0.1},
                         {"turn": "left"}, {"straight": 0.3}], offline_points_s=[0.05]),
         "not inside the maze"),
    ],
)
def test_schema_refuses_with_one_line(spec, words):
    with pytest.raises(LayoutError) as err:
        _check(spec)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_broken_json_names_the_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"name": "broken", "segments": [')
    with pytest.raises(LayoutError, match=r"broken\.json: broken JSON .* line 1"):
        read_layout_file(path)


def test_layout_search_path_comes_first(tmp_path, monkeypatch):
    """D-LAY-1: $SRLVIC_LAYOUT_PATH's directories are searched before tasks/layouts/."""
    from tasks import layouts

    spec = json.loads((LAYOUT_DIR / "straight.json").read_text())
    (tmp_path / "mine.json").write_text(json.dumps(dict(spec, name="mine")))
    (tmp_path / "shape_1.json").write_text(json.dumps(dict(spec, name="shape_1")))
    assert "mine" not in layouts.available_layouts()
    monkeypatch.setenv("SRLVIC_LAYOUT_PATH", str(tmp_path))
    assert {"mine", "shape_1", "straight"} <= set(layouts.available_layouts())
    assert layouts.layout_file("mine") == tmp_path / "mine.json"
    assert layouts.layout_file("shape_1") == tmp_path / "shape_1.json"  # first match wins
    assert layouts.layout_file("straight") == LAYOUT_DIR / "straight.json"
    assert layouts.layout_file("nowhere") is None
