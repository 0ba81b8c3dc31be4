"""A task written in Python binds beside the scene's plugins, and its rows are checked as a
plugin's are."""

import numpy as np
import pytest

import fulcrum
from conftest import REPO

CHANNEL = REPO / "tasks" / "channel_slu.toml"  # the gripper pushed +x at 1 mm/s


class Plane:
    """Keeps a frame's origin on the positive side of a plane: n·p >= c (m), as the rate
    row n·J_v ṡ >= -gain·(n·p - c)/dt."""

    def __init__(self, normal, c, frame="gripper", gain=1.0):
        self.n, self.c, self.frame, self.gain = np.asarray(normal, float), c, frame, gain

    def shape(self):
        return {"inequality_rows": 1, "outputs": ["distance"]}

    def update(self, tick, rows):
        d = self.n @ tick.pose(self.frame)[:3, 3] - self.c
        rows.g[0] = self.n @ tick.jacobian(self.frame)[:3]
        rows.h[0] = -self.gain * d / tick.dt
        rows.outputs[0] = d


def step(ctl, ticks, probe):
    q = ctl.start.copy()
    xs = []
    for _ in range(ticks):
        qdot = ctl.tick(q)
        assert ctl.status == "Solved", ctl.explain()
        xs.append(probe.last)
        q = q + qdot * ctl.dt
    return np.array(xs)


class Probe(Plane):
    """A plane that also records the frame's x at each tick (a task sees the poses)."""

    last = np.nan

    def update(self, tick, rows):
        self.last = tick.pose(self.frame)[0, 3]
        super().update(tick, rows)


def test_a_plane_fixture_in_python_holds_the_pushed_gripper():
    free = fulcrum.load(CHANNEL)
    probe = Probe([0.0, 0.0, 1.0], -1.0)  # a plane far away: never binds
    free.add_task("probe", probe)
    xs_free = step(free.controller(), 300, probe)
    x0 = xs_free[0]
    assert xs_free[-1] - x0 > 2.5e-3, "the push moves the gripper +x"

    held = fulcrum.load(CHANNEL)
    wall = Probe([-1.0, 0.0, 0.0], -(x0 + 1e-3))  # x <= x0 + 1 mm
    held.add_task("plane", wall)
    ctl = held.controller()
    xs = step(ctl, 300, wall)
    assert xs.max() <= x0 + 1e-3 + 1e-9, xs.max() - x0
    assert xs[-1] - x0 > 0.99e-3, "it reached the wall"
    assert ctl.explain()["active_per_task"]["plane"] == 1


def test_a_python_tasks_bad_rows_fail_the_tick_naming_the_task(work):
    class Bad(Plane):
        def update(self, tick, rows):
            super().update(tick, rows)
            rows.h[0] = np.nan

    scene = fulcrum.load(CHANNEL)
    scene.add_task("bad", Bad([0, 0, 1.0], -1.0))
    ctl = scene.controller()
    with pytest.raises(fulcrum.FulcrumError, match="bad.*rows.h\\[0\\] = NaN is not finite"):
        ctl.tick(ctl.start)

    class Raises(Plane):
        def update(self, tick, rows):
            raise RuntimeError("my bug")

    scene = fulcrum.load(CHANNEL)
    scene.add_task("raises", Raises([0, 0, 1.0], -1.0))
    ctl = scene.controller()
    with pytest.raises(fulcrum.FulcrumError, match="raises.*my bug"):
        ctl.tick(ctl.start)
    with pytest.raises(ValueError, match="already|of that name"):
        scene.add_task("raises", Plane([0, 0, 1.0], -1.0))
    # In a run, the failing tick ends the run as a failing plugin's does: stopped, the
    # exception's words in what the run said.
    run = scene.run(duration=0.1, out=work / "raises")
    assert run.ended != "completed" and run.exit_code != 0, run
    assert any("my bug" in m for m in run.messages + run.report), run.messages


def test_a_plane_fixture_in_python_binds_in_a_run_as_in_the_stepped_controller(work):
    """`scene.run` runs the Python task in the run's own loops: the wall holds, the log
    names the task (as written in Python), and the run's trajectory is the stepped one."""
    probe_scene = fulcrum.load(CHANNEL)
    ctl = probe_scene.controller()
    kin = probe_scene.kinematics()
    x0 = kin.pose(ctl.start, "gripper")[0, 3]
    held = fulcrum.load(CHANNEL)
    held.add_task("plane", Plane([-1.0, 0.0, 0.0], -(x0 + 1e-3)))
    run = held.run(duration=3.0, out=work / "plane")
    assert run.ended == "completed" and run.exit_code == 0, run.messages
    assert run.summary["status_counts"]["solved"] == 300, run.summary
    tr = run.trajectory
    assert "plane.active" in tr, sorted(tr)
    assert tr["plane.active"].max() == 1, "the wall bound"
    tasks = {t["name"]: t for t in run.log.metadata["tasks"]}
    assert "Python" in tasks["plane"]["written_in"], tasks["plane"]
    assert tasks["plane"]["rows"]["inequality"] == 1
    # The same scene stepped from Python: the same commanded states to the bit.
    stepped = held.controller()
    q = stepped.start.copy()
    names = stepped.joints
    for k in range(300):
        q = q + stepped.tick(q) * stepped.dt
    for i, name in enumerate(names):
        assert tr[name][-1] == q[i], name


def test_an_infeasible_tick_is_explained_with_its_conflicting_tasks():
    """A Python task that asks theta_l to bend at 10 deg/s against the SLU's 5 deg/s
    limit: the tick is infeasible and explain() names the conflict."""

    class Hurry:
        def shape(self):
            return {"inequality_rows": 1}

        def update(self, tick, rows):
            rows.g[0] = 0.0
            rows.g[0, i] = 1.0
            rows.h[0] = np.radians(10.0)

    scene = fulcrum.load(REPO / "tasks" / "suture_slu.toml")
    i = [j["name"] for j in scene.joints].index("theta_l")
    scene.add_task("hurry", Hurry())
    ctl = scene.controller()
    qdot = ctl.tick(ctl.start)
    e = ctl.explain()
    assert ctl.status == "Infeasible", e
    assert not qdot.any(), "an infeasible tick holds"
    # A minimal set: the hurry and a limit it breaks (the joint's own speed limit, or the
    # backbones' 1 mm/s, which caps theta_l's rate too).
    conflict = set(e["conflicting_tasks"])
    assert "hurry" in conflict and conflict & {"limits", "backbone_speed"}, e
    ok = fulcrum.load(REPO / "tasks" / "suture_slu.toml").controller()
    ok.tick(ok.start)
    assert ok.explain()["conflicting_tasks"] == []
