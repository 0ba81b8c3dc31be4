"""The `fulcrum` package against the CLI of the same build and an independent solver."""

import subprocess

import numpy as np
import pytest
import scipy.sparse as sp

import clarabel
import fulcrum
from conftest import BIN, PANICKY, REPO

SUTURE = REPO / "tasks" / "suture_slu.toml"


def cli_run(scene, out, *args):
    done = subprocess.run(
        [str(BIN), "run", "--no-plots", "--out", str(out), *args, str(scene)],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_a_scene_lists_its_joints_tools_and_tasks():
    scene = fulcrum.load(SUTURE)
    assert scene.name == "suture_slu"
    names = [j["name"] for j in scene.joints]
    assert len(names) == 8 and "theta6" in names, names
    d1 = scene.joints[0]
    assert d1["unit"] == "m" and d1["lower"] < d1["upper"]
    assert scene.tools, scene.tools
    assert "suture" in [t["name"] for t in scene.tasks]


def test_a_refused_scene_raises_scene_error_with_its_location(work):
    bad = work / "bad.toml"
    bad.write_text(SUTURE.read_text().replace('dt = "10 ms"', 'dt = "ten ms"', 1))
    assert 'dt = "ten ms"' in bad.read_text()
    with pytest.raises(fulcrum.SceneError) as e:
        fulcrum.load(bad)
    assert "bad.toml:" in str(e.value), str(e.value)
    with pytest.raises(fulcrum.SceneError):
        fulcrum.load(work / "missing.toml")


def test_scene_run_writes_the_clis_trajectory_to_the_bit(work):
    scene = fulcrum.load(SUTURE)
    run = scene.run(duration=2.0, out=work / "py")
    assert run.ended == "completed" and run.exit_code == 0, run.messages
    assert run.summary["status_counts"] == {"solved": 200}, run.summary["status_counts"]
    cli = cli_run(SUTURE, work / "cli", "--duration", "2s")
    py_csv = (work / "py" / "trajectory.csv").read_bytes()
    assert py_csv == (cli / "trajectory.csv").read_bytes()
    theta6 = run.trajectory["theta6"]
    assert theta6.dtype == np.float64 and theta6.shape == (201,)
    assert np.all(np.isfinite(theta6))


def test_ticking_from_python_reproduces_the_runs_trajectory_to_the_bit(work):
    cli = cli_run(SUTURE, work / "cli")
    ref = fulcrum.read_trajectory(cli / "trajectory.csv")
    ctl = fulcrum.load(SUTURE).controller()
    q = ctl.start.copy()
    ticks = len(ref["t"]) - 1
    assert ticks == 9000
    states = [q.copy()]
    for _ in range(ticks):
        qdot = ctl.tick(q)
        assert ctl.status == "Solved"
        q = q + qdot * ctl.dt
        states.append(q.copy())
    states = np.array(states)
    for i, j in enumerate(ctl.joints):
        assert np.array_equal(states[:, i], ref[j]), j


def solve_with_clarabel(qp):
    """min 1/2 x'Px + q'x s.t. Gx >= h, lb <= x <= ub, by clarabel's Python package."""
    n = qp["P"].shape[0]
    rows, rhs = [-qp["G"]], [-qp["h"]]
    for i in range(n):
        e = np.zeros((1, n))
        if np.isfinite(qp["lb"][i]):
            e[0, i] = -1.0
            rows.append(e.copy())
            rhs.append(np.array([-qp["lb"][i]]))
        if np.isfinite(qp["ub"][i]):
            e[0, i] = 1.0
            rows.append(e.copy())
            rhs.append(np.array([qp["ub"][i]]))
    assert qp["C"].shape[0] == 0, "the suture scene has no cones"
    a = np.vstack(rows)
    b = np.concatenate(rhs)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-12
    settings.tol_feas = 1e-12
    solver = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(qp["P"])),
        qp["q"],
        sp.csc_matrix(a),
        b,
        [clarabel.NonnegativeConeT(a.shape[0])],
        settings,
    )
    sol = solver.solve()
    assert str(sol.status) == "Solved", sol.status
    return np.array(sol.x)


def test_the_qp_as_solved_gives_the_same_rates_from_an_independent_solver():
    ctl = fulcrum.load(SUTURE).controller()
    q = ctl.start.copy()
    worst = 0.0
    for k in range(300):
        qdot = ctl.tick(q)
        if k % 30 == 0:
            x = solve_with_clarabel(ctl.qp(level=0))
            scale = max(1.0, np.max(np.abs(qdot)))
            worst = max(worst, np.max(np.abs(x - qdot)) / scale)
        q = q + qdot * ctl.dt
    assert worst <= 1e-9, worst
    with pytest.raises(ValueError, match="level 1"):
        ctl.qp(level=1)


def test_live_changes_are_applied_or_refused_as_over_zenoh():
    ctl = fulcrum.load(SUTURE).controller()
    ctl.tick(ctl.start)
    applied = ctl.set("suture.epsilon", "2e-4 mm")
    assert float(applied.split()[0]) == pytest.approx(2e-7), applied
    for name, value, why in [
        ("suture.epsilon", "-1 mm", "epsilon"),
        ("suture.epsilon", "5 s", "epsilon"),
        ("suture.nothing", "1", "nothing"),
        ("nobody.epsilon", "1 mm", "nobody"),
        ("suture", "1 mm", "TASK.PARAMETER"),
    ]:
        with pytest.raises(ValueError, match=why):
            ctl.set(name, value)
    qdot = ctl.tick(ctl.start)
    assert ctl.status == "Solved" and np.all(np.isfinite(qdot))
    info = ctl.explain()
    assert info["status"] == "Solved"
    assert set(info["active_per_task"]) >= {"suture"}
    # One level (the paper's problem), solved, its tasks named.
    [level] = info["levels"]
    assert level["level"] == 0 and level["solved"] and "suture" in level["tasks"]
    assert level["residual"] >= 0.0


def test_explain_says_which_levels_the_answer_meets_and_which_it_never_reaches():
    """The brief's example: the suture alone at level 0 (met exactly), the LARS's least
    motion at 1 (held back by the suture), the SLU's at 2, which levels 0 and 1 leave
    nothing to choose."""
    ctl = fulcrum.load(REPO / "tasks" / "bench" / "levels_3_dense.toml").controller()
    ctl.tick(ctl.start)
    levels = ctl.explain()["levels"]
    assert [l["level"] for l in levels] == [0, 1, 2]
    assert levels[0]["tasks"] == ["suture"] and levels[0]["residual"] <= 1e-20
    assert [l["solved"] for l in levels] == [True, True, False]
    # What holds each level back: nothing the suture; the suture, the LARS's motion.
    assert levels[0]["blocked_by"] == [] and levels[1]["blocked_by"] == ["suture (level 0)"]
    # Every level reached was solved: no lower level failed.
    assert ctl.explain()["lower_level_failure"] is None


def test_a_bad_state_raises_naming_the_joint():
    ctl = fulcrum.load(SUTURE).controller()
    q = ctl.start.copy()
    q[5] = np.nan
    with pytest.raises(ValueError, match="theta6.*not finite"):
        ctl.tick(q)
    q[5] = np.inf
    with pytest.raises(ValueError, match="theta6"):
        ctl.tick(q)
    with pytest.raises(ValueError, match="8 joints"):
        ctl.tick(np.zeros(3))
    assert ctl.ticks == 0
    ctl.tick(ctl.start)
    assert ctl.status == "Solved"


@pytest.mark.parametrize("where", ["create", "evaluate"])
def test_a_panicking_plugin_raises_and_the_interpreter_survives(work, where):
    assert PANICKY, "FULCRUM_PANICKY names the fixture plugin (tests/tests/python.rs)"
    scene_file = work / f"panicky_{where}.toml"
    scene_file.write_text(
        f'[[robot]]\nplugin = "{PANICKY}"\nparameters = {{ panic_in = "{where}" }}\n'
    )
    scene = fulcrum.load(scene_file)
    with pytest.raises(fulcrum.FulcrumError) as e:
        ctl = scene.controller()
        ctl.tick(ctl.start)
    assert "panicky" in str(e.value) and "panic" in str(e.value), str(e.value)
    # The interpreter and the module go on: another scene still runs.
    ctl = fulcrum.load(SUTURE).controller()
    ctl.tick(ctl.start)
    assert ctl.status == "Solved"


def test_the_log_reads_back_as_numpy_channels_equal_to_the_trajectory(work):
    run = fulcrum.load(SUTURE).run(duration=1.0, out=work / "run")
    log = run.log
    assert not log.truncated and log.damage == []
    assert log.metadata["scene"] == "suture_slu"
    joints = log["/joints/commanded"]
    assert joints["position"].shape == (101, 8)
    traj = run.trajectory
    for i, name in enumerate(log.metadata["joints"].split(",")):
        assert np.array_equal(joints["position"][:, i], traj[name]), name
    solver = log["/solver"]
    assert solver["active"]["suture"].shape == (101,)
    assert list(solver["status"]).count("solved") >= 100
    with pytest.raises(fulcrum.FulcrumError):
        bad = work / "not_a_log.mcap"
        bad.write_text("hello")
        fulcrum.read_log(bad)
