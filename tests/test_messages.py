"""Words a user acts on (issue 9, item 8): the advice of ``stalled``, the time line of a
result no phase ran for, the payload of the last progress line against the summary's, and
what a result file keeps of the iterates."""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROOT

import loadcap
from loadcap import load_task, solve
from loadcap.actuators import LinearTorqueSpeed
from loadcap.cli import last_payload_note, main, progress_line
from loadcap.ilp import IterationRecord, PayloadILP
from loadcap.result import STATUS_TEXT
from loadcap.solve import ITERATE_TORQUES, iterate_records

SEED = str(ROOT / "robots" / "yang3dof.toml")


def test_stalled_says_what_to_try(monkeypatch):
    run = PayloadILP.run

    def stalls(self, *args, **kwargs):  # the loop ends as a collapsed trust region would
        return dataclasses.replace(run(self, *args, **kwargs), status="stalled", message="x")

    monkeypatch.setattr(PayloadILP, "run", stalls)
    result = solve(load_task(SEED), nodes=10, max_iterations=2, simulate=False)
    assert result.status == "stalled"
    assert result.message == STATUS_TEXT["stalled"]
    for advice in ("another start", "--solver highs", "report"):
        assert advice in result.message
    assert "not a converged answer" in result.summary()


def test_a_refusal_before_any_phase_has_no_empty_parentheses():
    task = load_task(SEED)
    weak = LinearTorqueSpeed([1.0, 1.0, 1.0], [3.0, 3.0, 4.0])  # cannot hold the arm up
    result = solve(dataclasses.replace(task, actuators=weak), nodes=10)
    assert result.status == "infeasible" and result.iterations == 0
    (line,) = [line for line in result.summary().splitlines() if line.startswith("time:")]
    assert re.fullmatch(r"time: +\d+\.\d{3} s", line), line


def _record(payload_kg, violation, accepted=True):
    return IterationRecord(7, "payload", payload_kg, 0.1, 0.1, 1.0, accepted, 1.0, 0.1,
                           violation, "solved", 0.01)  # fmt: skip


def test_progress_marks_an_iterate_over_the_limits():
    assert "not a candidate" in progress_line(_record(30.5782, 2e-4), tolerance=1e-4)
    assert "not a candidate" not in progress_line(_record(30.5782, 5e-5), tolerance=1e-4)
    assert "not a candidate" not in progress_line(_record(30.5782, 2e-4, False), tolerance=1e-4)
    assert "not a candidate" not in progress_line(_record(30.5782, 2e-4))  # no tolerance


def test_the_summary_payload_and_the_last_progress_line_are_reconciled(capsys, monkeypatch):
    # the loop's last iterate exceeds a limit; the answer is an earlier, verified one
    answer = solve(load_task(SEED), nodes=10, max_iterations=1, simulate=False)
    answer.payload_kg = 30.5778
    answer.history = [{**answer.history[0], "iteration": 3, "payload_kg": 30.5778}]

    def fake_solve(task, callback=None, **kwargs):
        callback(_record(30.5782, 2e-3))
        return answer

    monkeypatch.setattr(sys.modules["loadcap.solve"], "solve", fake_solve)
    main(["solve", SEED, "--nodes", "10"])
    out, err = capsys.readouterr()
    assert "payload:         30.5778 kg" in out
    progress, note = err.splitlines()[:2]
    assert "30.5782 kg" in progress and "not a candidate answer" in progress
    assert note.startswith("loadcap: note: the payload reported, 30.5778 kg, is the best")
    assert "(iteration 3)" in note and "30.5782 kg" in note and "violation 0.002 exceeds" in note
    # agreeing numbers need no note
    assert last_payload_note(_record(30.5778, 0.0), answer, 1e-4) == ""


def test_a_result_keeps_few_iterate_torques():
    accepted = [
        (k, SimpleNamespace(payload_kg=float(k), tau=np.full((3, 2), k))) for k in range(100)
    ]
    records = iterate_records(accepted)
    assert [r["iteration"] for r in records] == list(range(100))
    assert [r["payload_kg"] for r in records] == [float(k) for k in range(100)]
    kept = [r["iteration"] for r in records if "tau" in r]
    assert len(kept) == ITERATE_TORQUES == 20
    assert kept[0] == 0 and kept[-1] == 99
    gaps = np.diff(kept)
    assert gaps.max() - gaps.min() <= 1  # evenly spread
    for r in records:
        if "tau" in r:
            np.testing.assert_array_equal(r["tau"], np.full((3, 2), r["iteration"]))
    few = iterate_records(accepted[:5])
    assert all("tau" in r for r in few)  # fewer than the cap: all kept
    assert iterate_records([]) == []


def test_a_real_result_file_keeps_few_torques(tmp_path):
    # pure successive LP (no interior-point phase, one grid): the seed task accepts ~25 LPs
    result = solve(
        load_task(SEED), nodes=20, max_iterations=40, simulate=False, interior_point=False,
        grid_continuation=False,
    )
    assert len(result.iterates) > ITERATE_TORQUES
    assert all("payload_kg" in d and "iteration" in d for d in result.iterates)
    with_tau = [d for d in result.iterates if "tau" in d]
    assert len(with_tau) == min(ITERATE_TORQUES, len(result.iterates))
    assert "tau" in result.iterates[0] and "tau" in result.iterates[-1]
    path = tmp_path / "r.json"
    result.to_json(path)
    again = loadcap.PayloadResult.from_json(path)
    assert [d["iteration"] for d in again.iterates] == [d["iteration"] for d in result.iterates]
    assert json.loads(path.read_text())["iterates"][-1]["tau"] == with_tau[-1]["tau"]


@pytest.mark.parametrize("command", ["solve", "show"])
def test_a_urdf_given_as_a_task_file_points_to_urdf(capsys, command):
    urdf = str(ROOT / "robots" / "yang3dof.urdf")
    code = main([command, urdf])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    line = err.strip()
    assert line.startswith("loadcap: error: ") and "\n" not in line
    assert "is a URDF, not a task file" in line and f"--urdf {urdf}" in line
