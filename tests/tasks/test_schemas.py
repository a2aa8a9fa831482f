"""D-LAY-2: the JSON Schemas of the data files (tasks/schemas) and their one-line messages."""

import json

import pytest

from tasks import scenarios, schemas
from tasks.layout_path import LAYOUT_DIR
from tasks.perturbations import PERTURBATION_DIR
from tasks.scenarios import SCENARIO_DIR

FILES = {"layout": LAYOUT_DIR, "perturbation": PERTURBATION_DIR, "scenario": SCENARIO_DIR}


@pytest.mark.parametrize("kind", schemas.KINDS)
def test_every_schema_is_valid_and_every_data_file_passes(kind):
    schemas.validator(kind).check_schema(schemas.schema(kind))
    files = sorted(FILES[kind].glob("*.json"))
    assert files
    for path in files:
        assert schemas.problem(kind, json.loads(path.read_text())) is None, path


@pytest.mark.parametrize("kind,spec,line", [
    ("layout", {"heading": [0, 1]}, "missing key(s) 'name', 'segments'"),
    ("layout", {"name": "a", "heading": [0, float("nan")], "segments": [{"straight": 1}]},
     "heading[1]=nan must be a finite number"),
    ("layout", {"name": "a", "heading": [0, 1], "segments": [{"straight": 1, "turn": "left"}]},
     "segments[0]={'straight': 1, 'turn': 'left'} must be {\"straight\": length_m} or "
     "{\"turn\": \"left\" | \"right\"}"),
    ("layout", {"name": "a", "heading": [0, 1], "segments": [{"straight": 1}],
                "extra_walls": [{"from": [0, 0]}]}, "missing key(s) 'extra_walls[0].to'"),
    ("layout", [1], "must be a JSON object"),
    ("perturbation", {"ft_delay_steps": 2.0},
     "ft_delay_steps=2.0 must be an integer in [0, 5] (physics steps)"),
    ("perturbation", {"ft_noise": [0.1, -1, 0, 0, 0, 0]},
     "ft_noise[1]=-1 must be a standard deviation >= 0"),
    ("perturbation", {"wall_solimp": [0.9, 1.2, 0.001, 0.5, 2]},
     "wall_solimp[1]=1.2 must be dmax in (0, 1)"),
    ("scenario", {"name": "x"}, "missing key(s) 'task'"),
    ("scenario", {"task": [1]}, "task=[1] must be a mapping of task-config keys"),
])
def test_the_best_match_is_one_line(kind, spec, line):
    assert schemas.problem(kind, spec) == line


def test_a_broken_scenario_file_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(scenarios, "SCENARIO_DIR", tmp_path)
    (tmp_path / "bad.json").write_text('{"name": "bad", "task": "shape_1"}')
    with pytest.raises(ValueError) as err:
        scenarios.load_scenario("bad")
    assert str(err.value) == (f"scenario file {tmp_path / 'bad.json'}: task='shape_1' must be a "
                              "mapping of task-config keys; fix the file")
