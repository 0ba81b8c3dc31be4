"""Scene variants and sweeps: one run per grid point, the same table from local processes
and from Ray in local mode."""

import shutil
import tempfile

import numpy as np
import pytest

import fulcrum
from conftest import SUTURE

EPSILONS = ["1e-4 mm", "2e-4 mm", "5e-4 mm", "1e-3 mm", "2e-3 mm"]
OMEGAS = ["0.5 deg/s", "1 deg/s", "2 deg/s", "4 deg/s"]
GRID = {"suture.epsilon": EPSILONS, "suture.omega": OMEGAS}


def test_a_variant_edits_the_scene_text_and_refuses_what_a_file_would():
    scene = fulcrum.load(SUTURE)
    v = scene.with_parameters({"suture.epsilon": "2e-4 mm", "suture.omega": 2.5})
    assert 'epsilon = "2e-4 mm"' in v.text and "omega = 2.5" in v.text
    assert 'epsilon = "1e-4 mm"' in scene.text, "the original is unchanged"
    # A parameter the scene does not write joins the task's table.
    w = scene.with_parameters({"lars_motion.robot": "lars"})
    assert w.text.count('robot = "lars"') >= 1
    with pytest.raises(fulcrum.SceneError, match="no task `nobody`"):
        scene.with_parameters({"nobody.epsilon": "1 mm"})
    with pytest.raises(ValueError, match="TASK.PARAMETER"):
        scene.with_parameters({"epsilon": "1 mm"})
    bad = scene.with_parameters({"suture.epsilon": "5 s"})
    with pytest.raises(fulcrum.SceneError, match="epsilon"):
        bad.controller()


def table_without_folders(table):
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    return [{k: v for k, v in r.items() if k != "out"} for r in rows]


def test_a_sweep_of_twenty_runs_gives_the_same_table_from_processes_and_from_ray(work):
    processes = fulcrum.sweep(SUTURE, GRID, out=work / "p", duration=0.3, workers=2)
    rows = table_without_folders(processes)
    assert len(rows) == 20
    for r in rows:
        assert r["ended"] == "completed" and r["solved"] == 30 and r["exit_code"] == 0, r
        # The suture turns at its omega for 0.3 s: the variant ran, not the scene.
        omega = float(r["suture.omega"].split()[0])
        assert r["rotation_deg"] == pytest.approx(omega * 0.3, rel=1e-6), r
        assert r["max_drift_m"] < 1e-9, r
    assert [(r["suture.epsilon"], r["suture.omega"]) for r in rows] == [
        (e, o) for e in EPSILONS for o in OMEGAS
    ]
    import ray

    # Ray's session folder of its own (a short path: Ray's sockets live in it), removed
    # after, so a test run leaves nothing in /tmp/ray.
    session = tempfile.mkdtemp(prefix="fray")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=session)
    try:
        by_ray = fulcrum.sweep(SUTURE, GRID, out=work / "r", duration=0.3, executor="ray")
    finally:
        ray.shutdown()
        shutil.rmtree(session, ignore_errors=True)
    assert table_without_folders(by_ray) == rows
    with pytest.raises(ValueError, match="executor"):
        fulcrum.sweep(SUTURE, GRID, out=work / "x", executor="dask")


def test_a_sweeps_runs_are_the_variants_runs(work):
    table = table_without_folders(
        fulcrum.sweep(SUTURE, {"suture.omega": ["3 deg/s"]}, out=work / "one", duration=0.2)
    )
    direct = fulcrum.load(SUTURE).with_parameters({"suture.omega": "3 deg/s"})
    run = direct.run(duration=0.2, out=work / "direct")
    assert table[0]["rotation_deg"] == run.summary["rotation_deg"]
    swept = fulcrum.read_trajectory(work / "one" / "run_00000" / "trajectory.csv")
    for k, v in run.trajectory.items():
        assert np.array_equal(v, swept[k]), k


def test_the_notebook_example_runs(work, monkeypatch):
    import runpy
    import sys

    from conftest import REPO

    example = REPO / "examples" / "python" / "suture_study.py"
    monkeypatch.setattr(sys, "argv", [str(example), "--out", str(work / "study"), "--no-plot"])
    ns = runpy.run_path(str(example))
    rows, (t, theta6) = ns["main"]()
    assert [r["solved"] for r in rows] == [200] * 4
    # 1 deg/s for 2 s: 2 deg, as the paper's needle turns.
    one = next(r for r in rows if r["suture.omega"] == "1 deg/s")
    assert one["rotation_deg"] == pytest.approx(2.0, rel=1e-6)
    assert len(t) == 300 and np.all(np.isfinite(theta6))
