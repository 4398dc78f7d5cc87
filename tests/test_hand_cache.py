"""The cross-check model's disk cache (loadcap.dynamics.hand_cache).

Reference: the model built from the URDF with yourdfpy in the same test: a cached model must
give the same torques to the last bit (the same arrays through the same code), and any change
of the URDF's bytes, the payload shape or a locked joint must be a new entry.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import loadcap
from loadcap.dynamics import hand_cache
from loadcap.dynamics.rodrigues_lagrange import RodriguesLagrangeModel
from loadcap.solve import hand_model_arguments
from tests.test_hand_process import run

ROOT = Path(__file__).resolve().parent.parent
SEED_TASK = ROOT / "robots" / "yang3dof.toml"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(hand_cache.CACHE_ENV, str(folder))
    return folder


@pytest.fixture
def arguments(tmp_path):
    """The seed task's arguments, its URDF copied where a test may change it."""
    args = hand_model_arguments(loadcap.load_task(SEED_TASK))
    urdf = tmp_path / "arm.urdf"
    shutil.copy(args["path"], urdf)
    return {**args, "path": str(urdf)}


def _torques(model, seed=0):
    rng = np.random.default_rng(seed)
    q, v, a = (rng.uniform(-1.5, 1.5, (40, model.nv)) for _ in range(3))
    return model.inverse_dynamics(q, v, a, 17.5)


def test_a_built_model_is_kept_and_the_cached_one_is_the_same(cache, arguments):
    assert not hand_cache.has(arguments)
    built = RodriguesLagrangeModel.from_urdf(**arguments)
    assert hand_cache.has(arguments)
    assert len(list(cache.glob("*.npz"))) == 1
    cached = hand_cache.load(arguments)
    assert cached is not None and cached is not built
    np.testing.assert_array_equal(_torques(cached), _torques(built))
    assert cached.joint_names == built.joint_names
    np.testing.assert_array_equal(
        _torques(cached.with_armature([0.1, 0.2, 0.3])),
        _torques(built.with_armature([0.1, 0.2, 0.3])),
    )
    # and from_urdf itself answers from the cache now
    again = RodriguesLagrangeModel.from_urdf(**arguments)
    np.testing.assert_array_equal(_torques(again), _torques(built))


def test_a_changed_urdf_payload_or_lock_is_a_new_entry(cache, arguments):
    first = RodriguesLagrangeModel.from_urdf(**arguments)
    urdf = Path(arguments["path"])
    text = urdf.read_text()
    start = text.rindex('<mass value="') + len('<mass value="')  # the tip link
    end = text.index('"', start)
    urdf.write_text(text[:start] + repr(2.0 * float(text[start:end])) + text[end:])
    assert not hand_cache.has(arguments)  # the bytes changed: not the old entry
    heavier = RodriguesLagrangeModel.from_urdf(**arguments)
    assert np.max(np.abs(_torques(heavier) - _torques(first))) > 1e-6
    other_com = {**arguments, "payload_com": (0.0, 0.0, 0.1)}
    assert not hand_cache.has(other_com)
    assert hand_cache.key(other_com) != hand_cache.key(arguments)
    locked = {**arguments, "locked_joints": {first.joint_names[1]: 0.3}}
    assert hand_cache.key(locked) != hand_cache.key(arguments)
    assert len(list(cache.glob("*.npz"))) == 2


def test_off_and_unwritable_caches_change_nothing(tmp_path, arguments, monkeypatch):
    monkeypatch.setenv(hand_cache.CACHE_ENV, "off")
    assert hand_cache.cache_dir() is None
    RodriguesLagrangeModel.from_urdf(**arguments)
    assert not hand_cache.has(arguments)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv(hand_cache.CACHE_ENV, str(blocker / "cache"))
    model = RodriguesLagrangeModel.from_urdf(**arguments)  # cannot write: silently not kept
    assert model.nv == 3
    assert not hand_cache.has(arguments)


def test_a_damaged_entry_is_built_again(cache, arguments):
    built = RodriguesLagrangeModel.from_urdf(**arguments)
    (entry,) = cache.glob("*.npz")
    entry.write_bytes(b"not an npz file")
    assert hand_cache.load(arguments) is None
    rebuilt = RodriguesLagrangeModel.from_urdf(**arguments)
    np.testing.assert_array_equal(_torques(rebuilt), _torques(built))
    assert hand_cache.load(arguments) is not None  # written again


def test_a_cached_model_needs_no_yourdfpy_and_no_child(cache):
    """In a new process with the entry in place: no child process is started and yourdfpy is
    never imported, and the solve's cross-check still runs (on the cached model)."""
    task_args = hand_model_arguments(loadcap.load_task(SEED_TASK))
    RodriguesLagrangeModel.from_urdf(**task_args)
    out = run(
        f"""
        import json, sys
        import loadcap
        from loadcap.dynamics import hand_process
        from loadcap.solve import hand_model_arguments
        task = loadcap.load_task({str(SEED_TASK)!r}).with_settings(nodes=12)
        child = hand_process.start(hand_model_arguments(task))
        result = loadcap.solve(task, grid_continuation=False)
        print(json.dumps({{
            "child": child is not None,
            "yourdfpy": "yourdfpy" in sys.modules,
            "rl_correction": result.verification.get("correction_rl_max"),
            "discrepancy": result.verification.get("model_discrepancy"),
            "status": result.status,
        }}))
        """,
        env={**os.environ, hand_cache.CACHE_ENV: str(cache)},
    )
    assert out["child"] is False and out["yourdfpy"] is False
    assert out["status"] == "converged"
    # the cross-check ran on the cached model: the two models agree to rounding
    assert out["rl_correction"] is not None and out["discrepancy"] is not None
    assert 0.0 <= out["discrepancy"] <= 1e-9
