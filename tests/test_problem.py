"""Problem files: the shipped ones load; every broken one gives a ProblemFileError."""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pss_opt as pss
from pss_opt.problem import PROBLEMS_DIR, _Reader


def _dump(data, prefix=()) -> str:
    """A tiny TOML writer for the mutated dictionaries (tables, arrays of tables, scalars)."""
    lines, tables = [], []

    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\\\", "\\\\\\\\").replace('"', '\\\\"') + '"'
        if isinstance(v, float):
            return repr(v) if np.isfinite(v) else ("nan" if np.isnan(v) else
                                                   ("inf" if v > 0 else "-inf"))
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f'"{k}" = {scalar(x)}' for k, x in v.items()) + "}"
        return str(v)

    for key, value in data.items():
        if isinstance(value, dict) and key != "target":
            tables.append((key, value, False))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables.append((key, value, True))
        else:
            lines.append(f'"{key}" = {scalar(value)}')
    for key, value, many in tables:
        name = ".".join(f'"{p}"' for p in (*prefix, key))
        for item in (value if many else [value]):
            lines.append(f"[[{name}]]" if many else f"[{name}]")
            lines.append(_dump(item, (*prefix, key)))
    return "\n".join(lines)


@pytest.fixture(scope="module")
def sources():
    return {p.stem: tomllib.loads(p.read_text()) for p in sorted(PROBLEMS_DIR.glob("*.toml"))}


def test_shipped_problems_load():
    assert pss.problem_names() == ("case1", "case2", "case3")
    for name in pss.problem_names():
        problem = pss.load_problem(name)
        assert problem.name == name
        assert problem.exploration_steps > 0 and problem.tasks
    assert len([t for n in pss.problem_names() for t in pss.load_problem(n).tasks]) == 7


def test_load_by_path_equals_load_by_name():
    by_path = pss.load_problem(PROBLEMS_DIR / "case2.toml")
    by_name = pss.load_problem("case2")
    assert by_path.observation_names == by_name.observation_names
    assert by_path.tasks == by_name.tasks


def test_paper_settings(sources):
    c1, c2, c3 = (pss.load_problem(n) for n in ("case1", "case2", "case3"))
    assert c1.floor == 0.0 and c1.observation_names == ("hand.x", "hand.y", "box.x", "ball.x")
    box = c1.objects[0]
    assert (box.start_low[0], box.start_high[0]) == (0.6, 0.9)  # paper: 0.6 ≤ q1 ≤ 0.9
    assert c1.objects[1].start[0] == 1.6 and c1.objects[1].start_low is None
    assert c2.observation_names == ("hand.x", "hand.y", "ball.x", "ball.y")
    assert c3.observation_names == ("hand.x", "hand.y", "tool.x", "tool.y", "tool.angle",
                                    "ball.x", "ball.y")
    assert c3.hand.shape == "point" and c3.objects[0].sticky
    assert [s.steps for s in c1.schedule] == [3000, 200, 200]
    assert [s.steps for s in c2.schedule] == [3000, 1000]
    assert [s.steps for s in c3.schedule] == [3000, 3000, 6000]
    assert c2.schedule[1].reset_interval == 50
    # the paper runs its stages once; the problem files ask for four runs (issue #4)
    assert (c1.runs, c2.runs, c3.runs) == (4, 4, 4)
    targets = {t.name: dict(t.target) for p in (c1, c2, c3) for t in p.tasks}
    assert targets["push-ball-with-box"] == {"ball.x": 1.9}
    assert targets["push-ball"] == {"ball.x": 0.86, "ball.y": 0.04}
    assert all(t.tolerance <= 0.02 for p in (c1, c2, c3) for t in p.tasks)


def test_nested_and_quoted_target_keys_are_the_same(tmp_path, sources):
    data = copy.deepcopy(sources["case2"])
    text = _dump(data).replace('"target" = {"hand.x" = 1.4, "hand.y" = 0.4}',
                               "target = { hand = { x = 1.4, y = 0.4 } }")
    path = tmp_path / "nested.toml"
    path.write_text(text)
    assert dict(pss.load_problem(path).tasks[0].target) == {"hand.x": 1.4, "hand.y": 0.4}


BAD = [
    (lambda d: d.pop("arm"), "arm", "missing"),
    (lambda d: d["arm"].pop("base"), "arm.base", "missing"),
    (lambda d: d["arm"].update(max_step=-0.1), "arm.max_step", "positive"),
    (lambda d: d["arm"].update(max_step="fast"), "arm.max_step", "number"),
    (lambda d: d["arm"].update(urdf="nope.urdf"), "arm.urdf", "does not exist"),
    (lambda d: d["arm"].update(theta0=[0.1, 0.2, 0.3], lower=[0, 0]), "arm.lower", "3 numbers"),
    (lambda d: d["hand"].update(shape="square"), "hand.shape", "one of"),
    (lambda d: d["hand"].update(radius=-1.0), "hand.radius", "positive"),
    (lambda d: d["objects"][0].update(radius=-0.1), "objects[0].radius", "positive"),
    (lambda d: d["objects"][0].update(shape="blob"), "objects[0].shape", "one of"),
    (lambda d: d["objects"][0].update(start=[0.9]), "objects[0].start", "2 numbers"),
    (lambda d: d["objects"][0].update(colour="red"), "objects[0].colour", "not a known key"),
    (lambda d: d["objects"][0].update(start=[0.9, 0.75]), "objects", "overlap"),
    (lambda d: d.update(plane="diagonal"), "plane", "one of"),
    (lambda d: d["schedule"]["stages"][0].update(kind="dance"), "schedule.stages[0].kind",
     "one of"),
    (lambda d: d["schedule"]["stages"][0].update(steps=0), "schedule.stages[0].steps", "≥ 1"),
    (lambda d: d["schedule"].update(runs=0), "schedule.runs", "≥ 1"),
    (lambda d: d["schedule"].update(runs=2.5), "schedule.runs", "an integer"),
    (lambda d: d["tasks"][0]["target"].update({"moon.x": 1.0}), "tasks[0].target.moon.x",
     "observation name"),
    (lambda d: d["tasks"][1]["target"].pop("ball.y"), "tasks[1].target", "every coordinate"),
    (lambda d: d["tasks"][0].update(tolerance=0.0), "tasks[0].tolerance", "positive"),
    (lambda d: (_box_ball(d), d["tasks"][1]["target"].update({"ball.angle": 0.3})),
     "tasks[1].target.ball.angle", "no angle"),
]


def _box_ball(data):
    """case 2 with its ball a box free in the plane (observed x, y and angle)."""
    ball = data["objects"][0]
    ball.pop("radius")
    ball.update(shape="box", size=[0.2, 0.2], start=[*ball["start"], 0.3])


@pytest.mark.parametrize("mutate,key,words", BAD)
def test_bad_problem_files_name_the_file_the_key_and_the_fix(tmp_path, sources, mutate, key,
                                                             words):
    data = copy.deepcopy(sources["case2"])
    mutate(data)
    path = tmp_path / "bad.toml"
    path.write_text(_dump(data))
    with pytest.raises(pss.ProblemFileError) as info:
        pss.load_problem(path)
    assert info.value.key == key
    assert str(path) in str(info.value) and words in str(info.value)


def test_a_non_sticky_body_is_a_target_by_its_position(tmp_path, sources):
    """Pushes only translate a free body (world.geometry.push_out), so a box's target is
    its x and y: its angle is observed but never moves (a sticky tool's angle does)."""
    data = copy.deepcopy(sources["case2"])
    _box_ball(data)
    path = tmp_path / "box.toml"
    path.write_text(_dump(data))
    problem = pss.load_problem(path)
    assert "ball.angle" in problem.observation_names
    assert dict(problem.tasks[1].target) == {"ball.x": 0.86, "ball.y": 0.04}
    data["tasks"][1]["target"].pop("ball.y")
    path.write_text(_dump(data))
    with pytest.raises(pss.ProblemFileError, match="every coordinate of 'ball': ball.x, "
                                                   "ball.y$"):
        pss.load_problem(path)
    tool = pss.load_problem("case3").objects[0]
    assert tool.sticky and tool.shape.kind == "L"  # its targets still need the angle
    data = copy.deepcopy(sources["case3"])
    data["tasks"][0]["target"] = {"tool.x": 1.0, "tool.y": 0.5}
    path.write_text(_dump(data))
    with pytest.raises(pss.ProblemFileError, match="tool.angle, tool.x, tool.y"):
        pss.load_problem(path)


def test_overlapping_start_ranges_are_rejected(tmp_path, sources):
    data = copy.deepcopy(sources["case1"])
    data["objects"][1]["start"] = [1.15]  # the box reaches x = 1.1 from its start range
    path = tmp_path / "clash.toml"
    path.write_text(_dump(data))
    with pytest.raises(pss.ProblemFileError, match="'box' and 'ball' overlap"):
        pss.load_problem(path)


def test_unknown_problem_name_lists_the_choices():
    with pytest.raises(pss.UnknownNameError, match="case1"):
        pss.load_problem("case9")


def test_invalid_toml_is_a_problem_file_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("plane = [unclosed")
    with pytest.raises(pss.ProblemFileError, match="valid TOML"):
        pss.load_problem(path)


_values = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.floats(allow_nan=True),
                    st.text(max_size=4), st.lists(st.floats(-2, 2), max_size=4),
                    st.just({}), st.just([{}]))


def _paths(data, prefix=()):
    for key, value in data.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from _paths(value, (*prefix, key))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    yield from _paths(item, (*prefix, key, i))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=st.sampled_from(["case1", "case2", "case3"]), data=st.data())
def test_mutated_problem_files_give_only_problem_file_errors(sources, case, data):
    """Replace or delete any key with any value: loading either succeeds or raises a
    ProblemFileError (never a TypeError, KeyError, ...)."""
    source = copy.deepcopy(sources[case])
    paths = list(_paths(source))
    path = data.draw(st.sampled_from(paths))
    parent = source
    for part in path[:-1]:
        parent = parent[part]
    if data.draw(st.booleans()):
        del parent[path[-1]]
    else:
        parent[path[-1]] = data.draw(_values)
    reader = _Reader(Path(f"{case}-mutated.toml"))
    try:
        reader.problem(source)
    except pss.ProblemFileError as exc:
        assert exc.key and exc.expected
