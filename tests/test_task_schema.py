"""Task and CDMP files are validated as a whole; errors name file, skill and value."""

import json

import pytest

from lfdia_drake.cdmp import CartesianDmp, load_cdmp, save_cdmp
from lfdia_drake.common.errors import SchemaError
from lfdia_drake.data import example_path
from lfdia_drake.demonstration import read_demonstration
from lfdia_drake.mtm import learn_task, load_task, save_task


@pytest.fixture(scope="module")
def task_text(tmp_path_factory):
    path = tmp_path_factory.mktemp("task") / "task.json"
    save_task(path, learn_task(read_demonstration(example_path("pick_and_place.csv"))))
    return path.read_text()


def _edited(tmp_path, text, edit):
    data = json.loads(text)
    edit(data)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(data).replace('"__NaN__"', "NaN"))
    return path


def _set(*keys, value):
    def edit(data):
        node = data
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return edit


@pytest.mark.parametrize("edit, message", [
    (_set("skills", 2, "cdmp", "weights", 3, 1, value="__NaN__"),
     r"edited\.json: skills\[2\]\.cdmp\.weights\[3\]\[1\] = NaN: must be a finite number"),
    (_set("skills", 1, "stiffness", value="high"), r"edited\.json: skills\[1\]\.stiffness = 'high': .* not of type 'number'"),
    (_set("skills", 0, "n_basis", value=-3), r"skills\[0\]\.n_basis = -3: -3 is less than the minimum of 1"),
    (_set("skills", 3, "tau_demonstration_s", value="__NaN__"), r"skills\[3\]\.tau_demonstration_s = NaN: must be a finite"),
    (lambda d: d["skills"][4].pop("cdmp"), r"edited\.json: missing field 'cdmp' in skills\[4\]"),
    (_set("skills", 0, "name", value="moving"), r"skills\[0\]\.name = 'moving': 'moving' is not one of"),
    (_set("skills", 0, "n_basis", value=7), r"skills\[0\] \('reach'\)\.n_basis = 7 disagrees with its cdmp"),
])
def test_bad_task_values_are_refused_with_their_path(tmp_path, task_text, edit, message):
    with pytest.raises(SchemaError, match=message):
        load_task(_edited(tmp_path, task_text, edit))


def test_the_unedited_file_loads(tmp_path, task_text):
    path = tmp_path / "t.json"
    path.write_text(task_text)
    assert len(load_task(path).skills) == 6


def test_cdmp_file_with_nan_or_wrong_shape_is_refused(tmp_path):
    import numpy as np

    t = np.linspace(0, 1, 50)
    dmp = CartesianDmp.fit(t, np.c_[t, t, t], np.tile([1.0, 0, 0, 0], (50, 1)), n_basis=5, stiffness=100)
    path = save_cdmp(tmp_path / "c.json", dmp)
    text = path.read_text()
    data = json.loads(text)
    data["weights"] = data["weights"][:-1]
    path.write_text(json.dumps(data))
    with pytest.raises(SchemaError, match=r"c\.json: weights has 4 rows but n_basis = 5"):
        load_cdmp(path)
    data = json.loads(text)
    data["p_goal_m"][2] = "__NaN__"
    path.write_text(json.dumps(data).replace('"__NaN__"', "NaN"))
    with pytest.raises(SchemaError, match=r"c\.json: p_goal_m\[2\] = NaN: must be a finite number"):
        load_cdmp(path)
