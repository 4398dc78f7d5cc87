"""The Rodrigues-Lagrange cross-check built in a child process (loadcap.dynamics.hand_process).

This process has long imported the model's module, so the child is never used here: each
check runs a script in a fresh interpreter and compares what the child answered with the
model built in that interpreter afterwards (the reference: the same code, no pipe).
"""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "robots" / "yang3dof.toml"

pytestmark = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(),
    reason="the child process needs a POSIX fork",
)


def run(script: str, env: dict | None = None) -> dict:
    """Run ``script`` in a fresh interpreter (with ``env``, default this one's); the JSON it
    prints last."""
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_child_torques_equal_the_model_built_here():
    out = run(
        f"""
        import json, sys
        import numpy as np
        import loadcap
        from loadcap.dynamics import hand_process
        from loadcap.solve import hand_model_arguments
        task = loadcap.load_task({str(SEED)!r})
        child = hand_process.start(hand_model_arguments(task))
        assert child is not None, "no child started"
        rng = np.random.default_rng(1)
        q, v, a = (rng.uniform(-1, 1, (30, 3)) for _ in range(3))
        remote = child.inverse_dynamics(q, v, a, 12.5)
        remote_arm = child.with_armature([0.1, 0.2, 0.3]).inverse_dynamics(q[0], v[0], a[0], 0.0)
        loaded_here_before = hand_process.MODULE in sys.modules
        child.close()
        from loadcap.solve import hand_model
        local = hand_model(task)
        here = np.array([local.inverse_dynamics(q[k], v[k], a[k], 12.5) for k in range(30)])
        here_arm = local.with_armature([0.1, 0.2, 0.3]).inverse_dynamics(q[0], v[0], a[0], 0.0)
        print(json.dumps({{
            "diff": float(np.abs(remote - here).max()),
            "diff_armature": float(np.abs(remote_arm - here_arm).max()),
            "scale": float(np.abs(here).max()),
            "shape": list(remote.shape),
            "module_loaded_in_parent": loaded_here_before,
            "alive": child._process.is_alive(),
        }}))
        """
    )
    assert out["shape"] == [30, 3]
    assert out["diff"] <= 1e-12 * out["scale"]  # same code on both sides: rounding only
    assert out["diff_armature"] <= 1e-12 * out["scale"]
    assert not out["module_loaded_in_parent"]  # the point: the import happened elsewhere
    assert not out["alive"]


def test_child_reports_the_model_refusal_as_the_local_build_does():
    out = run(
        f"""
        import json
        import loadcap
        from loadcap.dynamics import hand_process
        from loadcap.errors import LoadcapError
        from loadcap.solve import hand_model_arguments
        task = loadcap.load_task({str(SEED)!r})
        arguments = {{**hand_model_arguments(task), "payload_frame": "no_such_link"}}
        child = hand_process.start(arguments)
        try:
            child.ready()
            remote = None
        except LoadcapError as exc:
            remote = [type(exc).__name__, str(exc)]
        child.close()
        from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel
        try:
            RodriguesLagrangeModel.from_urdf(**arguments)
            local = None
        except LoadcapError as exc:
            local = [type(exc).__name__, str(exc)]
        print(json.dumps({{"remote": remote, "local": local}}))
        """
    )
    assert out["local"] is not None and "no_such_link" in out["local"][1]
    assert out["remote"] == out["local"]


def test_solve_uses_the_child_and_falls_back_when_it_dies():
    out = run(
        f"""
        import json
        import loadcap
        from loadcap.dynamics import hand_process
        task = loadcap.load_task({str(SEED)!r}).with_settings(nodes=20)
        first = loadcap.solve(task)
        used_child = hand_process._started_before
        # the second solve in this process builds its model here (the module is loaded now)
        second = loadcap.solve(task)
        print(json.dumps({{
            "used_child": used_child,
            "first": first.verification,
            "second": second.verification,
            "status": [first.status, second.status],
        }}))
        """
    )
    assert out["used_child"]
    assert out["status"] == ["converged", "converged"]
    for key in ("first", "second"):
        v = out[key]
        assert "cross_check_unavailable" not in v
        assert v["model_discrepancy"] < 1e-9
    assert out["first"]["correction_rl_max"] == pytest.approx(
        out["second"]["correction_rl_max"], rel=1e-9, abs=1e-15
    )


def test_a_dead_child_is_replaced_by_the_local_model():
    out = run(
        f"""
        import json
        import loadcap
        from loadcap.dynamics import hand_process
        task = loadcap.load_task({str(SEED)!r}).with_settings(nodes=20)
        original = hand_process.start

        def start_then_kill(arguments):
            child = original(arguments)
            child.ready()
            child._process.kill()
            child._process.join()
            return child

        hand_process.start = start_then_kill
        result = loadcap.solve(task)
        print(json.dumps({{"status": result.status, "verification": result.verification}}))
        """
    )
    assert out["status"] == "converged"
    v = out["verification"]
    assert "cross_check_unavailable" not in v
    assert v["correction_rl_max"] is not None and v["model_discrepancy"] < 1e-9


def test_frame_not_found_survives_pickling():
    """The child sends its errors through a pipe: they must pickle with their words."""
    import pickle

    from loadcap.errors import FrameNotFound

    exc = FrameNotFound("tip", ["base", "link1"], "link")
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is FrameNotFound
    assert str(back) == str(exc) == "unknown link 'tip'; the model has: base, link1"
    assert (back.name, back.available) == ("tip", ["base", "link1"])
