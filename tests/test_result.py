"""Nothing lost: result files round-trip exactly, are written atomically, and the same input
gives the same result (bit-identical JSON apart from the timings)."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import ROOT

import loadcap
from loadcap import PayloadResult

SEED_TASK = ROOT / "robots" / "yang3dof.toml"


@pytest.fixture(scope="module")
def seed_task():
    return loadcap.load_task(SEED_TASK)


@pytest.fixture(scope="module")
def seed_40(seed_task):
    """Two solves of the seed task at 40 nodes (for the round trip and determinism)."""
    return loadcap.solve(seed_task, nodes=40), loadcap.solve(seed_task, nodes=40)


def _same_result(a: PayloadResult, b: PayloadResult) -> None:
    assert a.to_dict() == b.to_dict()
    for f in dataclasses.fields(PayloadResult):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        elif isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), f.name
        else:
            assert x == y, f.name


def test_round_trip_is_exact(seed_40, tmp_path):
    result = seed_40[0]
    assert result.status == "converged", result.message
    path = tmp_path / "r.json"
    text = result.to_json(path)
    again = PayloadResult.from_json(path)
    _same_result(result, again)
    # from the text as well, and writing it again gives the same bytes
    _same_result(result, PayloadResult.from_json(text))
    assert again.to_json() == text
    assert path.read_text() == text


@pytest.mark.parametrize(
    "changes",
    [
        {"shortest_feasible_duration_s": 0.29218750000000004, "status": "infeasible"},
        {"payload_kg": math.nan, "status": "lp_failure", "message": "clarabel: boom"},
        {"history": [], "iterates": [], "verification": {}, "timing_s": {}},
    ],
)
def test_round_trip_of_other_results(seed_40, changes):
    result = dataclasses.replace(copy.deepcopy(seed_40[0]), **changes)
    again = PayloadResult.from_json(result.to_json())
    _same_result(result, again)
    assert json.loads(result.to_json())["shortest_feasible_duration_s"] == changes.get(
        "shortest_feasible_duration_s"
    )


def _strip_timings(data: dict) -> dict:
    """The JSON without what measures time: ``timing_s``, LP times, simulation time, the
    grids' times."""
    data = copy.deepcopy(data)
    data.pop("timing_s")
    for record in data["history"]:
        record.pop("lp_time_s")
    for grid in data["grids"]:
        grid.pop("time_s")
    data["verification"].get("simulation", {}).pop("time_s", None)
    return data


def test_same_input_same_json(seed_40):
    a, b = (json.loads(r.to_json()) for r in seed_40)
    assert a["timing_s"] and a["history"][0]["lp_time_s"] >= 0  # timings are there ...
    assert _strip_timings(a) == _strip_timings(b)  # ... and the only difference
    text_a = json.dumps(_strip_timings(a), sort_keys=True)
    text_b = json.dumps(_strip_timings(b), sort_keys=True)
    assert text_a == text_b


# ------------------------------------------------------------------ atomic writes


def _leftovers(directory) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def small_result(seed_40):
    return seed_40[0]


@pytest.mark.parametrize("existing", [True, False])
@pytest.mark.parametrize(
    ("target", "error"),
    [
        ("os.replace", OSError("disk gone")),
        ("os.fsync", KeyboardInterrupt()),  # Ctrl-C in the middle of the write
        ("os.chmod", PermissionError("no")),
        ("json.dumps", ValueError("cannot serialise")),
    ],
)
def test_interrupted_write_leaves_the_old_file(
    small_result, tmp_path, monkeypatch, existing, target, error
):
    path = tmp_path / "result.json"
    if existing:
        path.write_text("old content")
    module, name = target.split(".")
    import loadcap.result as result_module

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(getattr(result_module, module), name, fail)
    with pytest.raises(type(error)):
        small_result.to_json(path)
    monkeypatch.undo()
    if existing:
        assert path.read_text() == "old content"
    else:
        assert not path.exists()
    assert _leftovers(tmp_path) == []


def test_write_failure_in_the_middle_of_the_text(small_result, tmp_path, monkeypatch):
    """The file object dies half-way through: the target still holds the old result."""
    path = tmp_path / "result.json"
    small_result.to_json(path)
    old = path.read_text()
    import loadcap.result as result_module

    real_fdopen = result_module.os.fdopen

    class HalfWriter:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()
            return False

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            self.fh.flush()
            raise OSError("no space left on device")

        def __getattr__(self, name):
            return getattr(self.fh, name)

    monkeypatch.setattr(
        result_module.os, "fdopen", lambda fd, mode: HalfWriter(real_fdopen(fd, mode))
    )
    changed = dataclasses.replace(small_result, message="another message")
    with pytest.raises(OSError, match="no space"):
        changed.to_json(path)
    monkeypatch.undo()
    assert path.read_text() == old
    assert PayloadResult.from_json(path).message == small_result.message
    assert _leftovers(tmp_path) == []


def test_successful_write_replaces_and_leaves_nothing(small_result, tmp_path):
    path = tmp_path / "result.json"
    path.write_text("old content")
    small_result.to_json(path)
    assert PayloadResult.from_json(path).to_dict() == small_result.to_dict()
    assert _leftovers(tmp_path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("{not json", "not a JSON result"),
        ("[1, 2]", "not an object"),
        ('{"status": "converged"}', "not a loadcap result"),
    ],
)
def test_from_json_refuses_what_is_not_a_result(tmp_path, text, words):
    path = tmp_path / "other.json"
    path.write_text(text)
    with pytest.raises(loadcap.InputError, match=words):
        PayloadResult.from_json(path)


def test_from_json_missing_file(tmp_path):
    with pytest.raises(loadcap.InputError, match="none.json.*does not exist"):
        PayloadResult.from_json(tmp_path / "none.json")


def test_grid_line_counts_subproblems_in_words(seed_40):
    """One subproblem is "1 subproblem" (a warm requested grid that its interior-point
    phase alone finishes), any other count is plural; the iterations line likewise."""
    grids = [
        dict(nodes=10, purpose="coarse", subproblems=11, payload_kg=86.0, status="converged"),
        dict(nodes=40, purpose="requested", subproblems=1, payload_kg=86.4, status="converged"),
    ]
    (line,) = dataclasses.replace(seed_40[0], grids=grids).grid_lines()
    assert "(coarse: 11 subproblems, " in line
    assert "(requested: 1 subproblem, " in line
    # the iterations line counts the same way
    one = [dict(seed_40[0].history[0], phase="payload")]
    assert dataclasses.replace(seed_40[0], history=one).iterations_text() == "1 LP"
    mixed = one * 2 + [dict(one[0], phase="interior")]
    text = dataclasses.replace(seed_40[0], history=mixed).iterations_text()
    assert text == "3 subproblems (2 LPs, 1 interior-point phase)"
