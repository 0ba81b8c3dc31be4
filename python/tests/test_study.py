"""Forward kinematics from Python, studies with seeds (the Monte Carlo example), and a run
stopped by Ctrl-C and by SIGTERM."""

import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import fulcrum
from conftest import REPO, SUTURE


def monte_carlo():
    path = REPO / "examples" / "python" / "suture_monte_carlo.py"
    spec = importlib.util.spec_from_file_location("suture_monte_carlo", path)
    module = importlib.util.module_from_spec(spec)
    # Registered by name, so that process workers can import its study function.
    sys.modules["suture_monte_carlo"] = module
    sys.path.insert(0, str(path.parent))
    spec.loader.exec_module(module)
    return module


def test_kinematics_poses_match_the_controllers_view_and_jacobians_match_differences():
    scene = fulcrum.load(SUTURE)
    kin = scene.kinematics()
    assert "gripper" in kin.frames and kin.joints == [j["name"] for j in scene.joints]
    rng = np.random.default_rng(7)
    q0 = scene.controller().start
    for _ in range(5):
        q = q0 + rng.uniform(-0.05, 0.05, len(q0))
        t = kin.pose(q, "gripper").copy()
        j = kin.jacobian(q, "gripper").copy()
        assert t.shape == (4, 4) and j.shape == (6, len(q))
        assert np.allclose(t[3], [0, 0, 0, 1]) and np.allclose(t[:3, :3].T @ t[:3, :3], np.eye(3))
        h = 1e-7
        for c in range(len(q)):
            dq = np.zeros(len(q))
            dq[c] = h
            tp, tm = kin.pose(q + dq, "gripper"), kin.pose(q - dq, "gripper")
            v = (tp[:3, 3] - tm[:3, 3]) / (2 * h)
            # ω from the rotation's derivative: skew(ω) = dR/dq · Rᵀ.
            w_hat = (tp[:3, :3] - tm[:3, :3]) / (2 * h) @ t[:3, :3].T
            w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
            # Central differences of step 1e-7: truncation ~1e-14, rounding ~1e-9.
            assert np.allclose(j[:3, c], v, atol=1e-8), (c, j[:3, c], v)
            assert np.allclose(j[3:, c], w, atol=1e-8), (c, j[3:, c], w)
    with pytest.raises(ValueError, match="no frame `nowhere`"):
        kin.pose(q0, "nowhere")
    with pytest.raises(ValueError, match="not finite"):
        kin.pose(np.full(len(q0), np.nan), "gripper")


def test_the_monte_carlo_study_without_error_is_the_ideal_run(work):
    mc = monte_carlo()
    scene = fulcrum.load(SUTURE)
    none = dict(zero_error_deg=0, zero_error_mm=0, length_error_mm=0, radius_error_mm=0)
    row = mc.suture_under_error(scene, seed=0, duration=1.0, encoder=False, **none)
    run = scene.run(duration=1.0, out=work / "ideal")
    assert row["solved"] == row["ticks"] == 100
    # The same chain at the same states: the run's drift and rotation, to rounding.
    assert abs(row["max_true_drift_m"] - run.summary["max_drift_m"]) <= 1e-15, row
    assert row["rotation_deg"] == pytest.approx(run.summary["rotation_deg"], abs=1e-9)
    assert row["max_believed_drift_m"] == row["max_true_drift_m"]


def test_a_monte_carlo_sweep_gives_the_same_table_from_processes_and_ray(work):
    """Two encoder-noise levels x 3 seeds, each run with its own calibration error (the
    study's defaults: zeros off by 0.05 deg and 0.05 mm, the SLU's length by 0.1 mm and
    its pitch radius by 0.05 mm, one sigma)."""
    mc = monte_carlo()
    grid = {"noise_counts": [0.0, 0.5]}
    kwargs = dict(duration=1.0, seeds=3, study=mc.suture_under_error)
    rows = fulcrum.sweep(SUTURE, grid, out=work / "p", workers=2, **kwargs)
    rows = rows.to_dict("records") if hasattr(rows, "to_dict") else rows
    assert [(r["noise_counts"], r["seed"]) for r in rows] == [
        (c, s) for c in (0.0, 0.5) for s in range(3)
    ]
    for r in rows:
        assert r["solved"] == r["ticks"] == 100, r
        if r["noise_counts"] == 0.0:
            # Quantized but noiseless, calibration off: the suture's rolling motion
            # (theta6 with delta) keeps the true centre too (measured 3e-18 m .. 2e-16 m).
            assert r["max_true_drift_m"] < 1e-12, r
        else:
            # Half a count of noise: the controller chases a centre that the noise moves
            # (measured 9.5e-6 m in 1 s, the epsilon sphere is 1e-7 m).
            assert r["max_true_drift_m"] > 1e-6, r
            assert r["max_believed_drift_m"] > 1e-6, r
    # The same seed, the same run.
    again = mc.suture_under_error(fulcrum.load(SUTURE), seed=1, duration=1.0, noise_counts=0.5)
    assert again == {k: rows[4][k] for k in again}, (again, rows[4])
    import ray

    session = tempfile.mkdtemp(prefix="fray")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=session)
    try:
        by_ray = fulcrum.sweep(SUTURE, grid, out=work / "r", executor="ray", **kwargs)
    finally:
        ray.shutdown()
        shutil.rmtree(session, ignore_errors=True)
    by_ray = by_ray.to_dict("records") if hasattr(by_ray, "to_dict") else by_ray
    assert by_ray == rows


def test_the_calibration_error_moves_the_model_not_the_suture_centre():
    """The truth is the scene with the SLU's parameters edited (`robot.slu.length`): its
    gripper is elsewhere, and yet the true centre holds (the rolling motion)."""
    scene = fulcrum.load(SUTURE)
    q = scene.controller().start
    truth = scene.with_parameters({"robot.slu.length": "46 mm"})
    assert 'length = "46 mm"' in truth.text
    moved = truth.kinematics().pose(q, "gripper")[:3, 3] - scene.kinematics().pose(q, "gripper")[:3, 3]
    assert np.linalg.norm(moved) > 5e-4, moved
    mc = monte_carlo()
    row = mc.suture_under_error(scene, seed=5, duration=1.0, encoder=False, length_error_mm=1.0)
    assert row["max_true_drift_m"] < 1e-12, row
    with pytest.raises(fulcrum.SceneError, match="no robot `arm`"):
        scene.with_parameters({"robot.arm.length": "1 mm"})
    with pytest.raises(fulcrum.SceneError, match="length"):
        scene.with_parameters({"robot.slu.length": "5 s"}).kinematics()


def test_seeds_and_study_arguments_need_a_study(work):
    with pytest.raises(ValueError, match="deterministic"):
        fulcrum.sweep(SUTURE, {}, out=work / "a", seeds=3)
    with pytest.raises(ValueError, match="argument of a study"):
        fulcrum.sweep(SUTURE, {"calibration_deg": [0.1]}, out=work / "b")
    with pytest.raises(ValueError, match="seeds"):
        fulcrum.sweep(SUTURE, {}, out=work / "c", seeds=[], study=len)


STOPPED_BY = """
import os, signal, sys, threading, time
import fulcrum
scene = fulcrum.load(sys.argv[1])
threading.Timer(1.0, lambda: os.kill(os.getpid(), getattr(signal, sys.argv[3]))).start()
t0 = time.monotonic()
try:
    run = scene.run(duration=3600.0, out=sys.argv[2])
    print("RETURNED", run.ended, flush=True)
except KeyboardInterrupt as e:
    print("INTERRUPTED", round(time.monotonic() - t0, 1), e, flush=True)
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_stops_a_python_run_with_its_folder_finished(work, sig):
    """An hour-long lockstep run, signalled after 1 s: Ctrl-C raises KeyboardInterrupt
    once the run is stopped; SIGTERM and SIGHUP stop it the same way and then end the
    process by the signal. Either way the summary is written and says a signal ended it."""
    out = work / f"stopped_{sig}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    p = subprocess.run(
        [sys.executable, "-c", STOPPED_BY, str(SUTURE), str(out), sig],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "signal", summary["ended"]
    assert f"{sig} received" in json.dumps(summary), summary
    if sig == "SIGINT":
        assert p.returncode == 0, p.stderr
        assert "INTERRUPTED" in p.stdout and str(out) in p.stdout, p.stdout + p.stderr
        elapsed = float(p.stdout.split()[1])
        assert elapsed < 10.0, p.stdout
    else:
        assert p.returncode == -getattr(signal, sig).value, (p.returncode, p.stdout, p.stderr)
        assert "RETURNED" not in p.stdout


def test_the_notebook_runs_cell_by_cell(work, monkeypatch):
    """examples/python/suture_monte_carlo.ipynb: nbformat 4, and its code cells run in
    order (the study cut to 2 levels x 2 seeds of 0.2 s)."""
    monte_carlo()
    nb = json.loads((REPO / "examples" / "python" / "suture_monte_carlo.ipynb").read_text())
    assert nb["nbformat"] == 4 and all("id" in c for c in nb["cells"])
    cells = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    assert "RUNS_PER_LEVEL" in cells[0]
    monkeypatch.chdir(work)
    namespace = {}
    exec(cells[0], namespace)
    namespace.update(RUNS_PER_LEVEL=2, DURATION=0.2, LEVELS=(0.0, 0.5))
    for cell in cells[1:]:
        exec(cell, namespace)
    assert len(namespace["rows"]) == 4 and namespace["row"]["ticks"] == 20
    assert [t["runs"] for t in namespace["table"]] == [2, 2]
