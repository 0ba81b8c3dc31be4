"""Fulcrum from Python: load a scene, run it as ``fulcrum run`` does, or step its
controller from your own simulator with numpy arrays (SI units; twists are [v; w]).

    import fulcrum
    scene = fulcrum.load("tasks/suture_slu.toml")   # fulcrum.SceneError: file:line:col
    run = scene.run(duration=1.0, out="runs/py")     # the CLI's run, same lifecycle
    run.trajectory["theta6"]                         # numpy columns of trajectory.csv
    ctl = scene.controller()
    qdot = ctl.tick(ctl.start)                       # one optimizer tick

The native module is ``fulcrum._fulcrum`` (framework/python). Plugins are found on
FULCRUM_PLUGIN_PATH, then in the folder of the build the module came from (the
workspace's target/debug or target/release), where ``cargo build`` puts them.
"""

import csv
import json
import os

import numpy as np

from . import _fulcrum
from ._fulcrum import FulcrumError, SceneError

__all__ = ["load", "sweep", "read_log", "read_trajectory", "Log", "Run", "FulcrumError", "SceneError"]

_own = _fulcrum.build_plugin_dir()
if _own:
    _path = [p for p in os.environ.get("FULCRUM_PLUGIN_PATH", "").split(os.pathsep) if p]
    if _own not in _path:
        os.environ["FULCRUM_PLUGIN_PATH"] = os.pathsep.join(_path + [_own])


def read_trajectory(path):
    """A trajectory.csv as a dict of numpy arrays by column: float64 for the numbers
    (parsed exactly: the file holds each value's shortest round-trip text), strings for a
    text column (`status`)."""
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    columns = {}
    for i, name in enumerate(header):
        cells = [r[i] for r in body]
        try:
            columns[name] = np.array([float(c) for c in cells], dtype=np.float64)
        except ValueError:
            columns[name] = np.array(cells)
    return columns


def _column(values):
    """A field over a channel's messages as numpy: float64 (NaN where a message has
    none or null) for numbers, (messages x k) for lists of k numbers, a dict of columns
    for nested objects, else a list."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    if present and all(isinstance(v, dict) for v in present):
        keys = sorted({k for v in present for k in v})
        return {k: _column([None if v is None else v.get(k) for v in values]) for k in keys}
    if present and all(isinstance(v, list) for v in present):
        widths = {len(v) for v in present}
        flat = [x for v in present for x in v]
        numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in flat)
        if numeric and len(widths) == 1 and len(present) == len(values):
            return np.array(values, dtype=np.float64).reshape(len(values), widths.pop())
    return list(values)


class Log:
    """A run log read back: `metadata` (the run's scene text, joints, tasks, units...),
    `truncated` (a killed run's log, read to its last whole record), `damage` (each
    damaged region said), and `channels`: per topic, `t` (the log time, s) and each field
    of its messages as a numpy column (lists of numbers as rows: `position` of
    `/joints/commanded` is (messages x joints))."""

    def __init__(self, raw):
        self.metadata = {}
        for k, v in raw["metadata"].items():
            try:
                self.metadata[k] = json.loads(v)
            except ValueError:
                self.metadata[k] = v
        self.truncated = raw["truncated"]
        self.damage = list(raw["damage"])
        by_topic = {}
        for topic, t, message in raw["messages"]:
            by_topic.setdefault(topic, []).append((t, message))
        self.channels = {}
        for topic, items in by_topic.items():
            messages = [m if isinstance(m, dict) else {"value": m} for _, m in items]
            keys = sorted({k for m in messages for k in m})
            columns = {k: _column([m.get(k) for m in messages]) for k in keys}
            columns["t"] = np.array([t for t, _ in items], dtype=np.float64)
            self.channels[topic] = columns

    def __getitem__(self, topic):
        return self.channels[topic]

    def __repr__(self):
        return f"Log(channels={sorted(self.channels)}, truncated={self.truncated})"


def read_log(path):
    """Reads a run.mcap (our own reader, framework/log): see ``Log``."""
    return Log(json.loads(_fulcrum.read_log_json(os.fspath(path))))


class Run:
    """A finished run: its folder, how it ended, its summary and its trajectory."""

    def __init__(self, raw):
        self.out = raw["out"]
        self.ended = raw["ended"]
        self.exit_code = raw["exit_code"]
        self.summary = json.loads(raw["summary"])
        self.report = list(raw["report"])
        self.messages = list(raw["messages"])
        self._trajectory = None

    @property
    def trajectory(self):
        """trajectory.csv as numpy columns (read once)."""
        if self._trajectory is None:
            self._trajectory = read_trajectory(os.path.join(self.out, "trajectory.csv"))
        return self._trajectory

    @property
    def log(self):
        """run.mcap read back (``fulcrum.read_log``)."""
        return read_log(os.path.join(self.out, "run.mcap"))

    def __repr__(self):
        return f"Run(out={self.out!r}, ended={self.ended!r}, exit_code={self.exit_code})"


class Scene:
    """A scene file, loaded and validated (see ``fulcrum.load``)."""

    def __init__(self, native):
        self._native = native

    name = property(lambda self: self._native.name)
    path = property(lambda self: self._native.path)
    joints = property(lambda self: self._native.joints, doc="name, unit, limits (SI)")
    tools = property(lambda self: self._native.tools, doc="tool frame names")
    tasks = property(lambda self: self._native.tasks, doc="name, plugin, level, weight")

    def run(self, duration=None, out=None, plots=False, solver=None):
        """Runs the scene through the CLI's lifecycle, its Python tasks too; returns a
        ``Run``. ``out`` is the output folder (default: a new runs/NAME-STAMP under the
        working directory). Ctrl-C stops the run as it stops ``fulcrum run`` (motion
        stopped, backend deactivated, folder finished), then raises ``KeyboardInterrupt``;
        SIGTERM, SIGHUP and the other stop signals left at their default stop it the same
        way, then end the process as they would have."""
        out = None if out is None else os.fspath(out)
        return Run(self._native.run(duration=duration, out=out, plots=plots, solver=solver))

    text = property(lambda self: self._native.text, doc="the scene's text as loaded or edited")

    def with_parameters(self, values):
        """This scene with task parameters set, ``{"suture.epsilon": "2e-4 mm"}``: a new
        ``Scene`` (the file is not written); ``SceneError`` if the edit is refused."""
        return Scene(self._native.with_parameters(dict(values)))

    def add_task(self, name, task, level=0, weight=1.0):
        """Adds a task written in Python (see docs/python.md): an object with ``shape()``
        and ``update(tick, rows)``, in ``controller()`` and in ``run()`` (the log's task
        list names it, written in Python: the scene's text alone does not make it)."""
        self._native.add_task(name, task, level=level, weight=weight)

    def controller(self, solver=None):
        """The scene's controller at its start state: ``tick(q)`` at t = k*dt."""
        return self._native.controller(solver=solver)

    def kinematics(self):
        """The scene's chain for forward kinematics: ``pose(q, frame)`` (4x4
        ``T_world_frame``), ``jacobian(q, frame)`` (6 x n, rows [v; w]), ``frames``."""
        return self._native.kinematics()

    def __repr__(self):
        return f"Scene({self.name!r})"


def load(path):
    """Loads a scene file; a refused one raises ``SceneError`` naming file:line:col."""
    return Scene(_fulcrum.load(os.fspath(path)))


from .sweep import sweep  # noqa: E402  (it imports this module's names at call time)
