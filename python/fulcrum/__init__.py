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

__all__ = ["load", "read_trajectory", "Run", "FulcrumError", "SceneError"]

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
        """Runs the scene through the CLI's lifecycle; returns a ``Run``. ``out`` is the
        output folder (default: a new runs/NAME-STAMP under the working directory)."""
        out = None if out is None else os.fspath(out)
        return Run(self._native.run(duration=duration, out=out, plots=plots, solver=solver))

    def controller(self, solver=None):
        """The scene's controller at its start state: ``tick(q)`` at t = k*dt."""
        return self._native.controller(solver=solver)

    def __repr__(self):
        return f"Scene({self.name!r})"


def load(path):
    """Loads a scene file; a refused one raises ``SceneError`` naming file:line:col."""
    return Scene(_fulcrum.load(os.fspath(path)))
