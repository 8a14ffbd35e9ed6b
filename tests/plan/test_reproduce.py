"""reproduce(): the report of issue 5 and the task figures, on case 1 (fast to learn)."""

import json

import pytest

from pss_opt.reproduce import reproduce


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    return out, reproduce("case1", seed=0, out_dir=out)


def test_report_keys_and_file(report):
    out, rep = report
    written = json.loads((out / "case1" / "report.json").read_text())
    assert written == json.loads(json.dumps(rep))
    for key in ("problem", "seed", "exploration_steps", "groups", "modes", "tasks",
                "kinematics", "timings"):
        assert key in rep
    assert rep["problem"] == "case1" and rep["seed"] == 0 and rep["runs"] == 4
    assert 4 * 3000 <= rep["exploration_steps"] <= 4 * 3400  # case1.toml: 4 runs
    assert sorted(a for g in rep["groups"] for a in g) == [0, 1, 2, 3]
    assert rep["modes"][0] == [0]
    assert set(rep["kinematics"]) == {"rms", "max"} and 0 < rep["kinematics"]["rms"] < 0.01
    names = [t["name"] for t in rep["tasks"]]
    assert names == ["reach", "push-box", "push-ball-with-box"]
    assert set(rep["timings"]) == {"learn_s", "plan_ms", "execute_s"}
    assert set(rep["timings"]["plan_ms"]) == set(names)


def test_report_tasks(report):
    out, rep = report
    for task in rep["tasks"]:
        for key in ("name", "target", "success", "final_error", "tolerance", "steps",
                    "modes_visited"):
            assert key in task
        assert task["tolerance"] == 0.02
        assert task["success"] == (task["final_error"] < task["tolerance"])
        assert (out / "case1" / f"{task['name']}.png").stat().st_size > 10_000
    reach = rep["tasks"][0]
    assert reach["success"] and reach["contact_steps"] == 0 and reach["modes_visited"] == [0]
    assert rep["tasks"][1]["success"]
