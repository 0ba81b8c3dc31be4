"""The cost of a task written in Python: channel_slu's tick from Python without and with
the plane fixture of docs/python.md (python/tests/test_python_task.py), alternating rounds.

    PYTHONPATH=<a folder with a release build's fulcrum/> python python/benchmarks/task_cost.py
"""

import pathlib
import statistics
import sys

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE))

import fulcrum  # noqa: E402
from test_python_task import CHANNEL, Plane  # noqa: E402
from tick_cost import python_tick_us  # noqa: E402


def median_tick_us(with_task, ticks=1500):
    scene = fulcrum.load(CHANNEL)
    if with_task:
        scene.add_task("plane", Plane([0, 0, 1.0], -1.0))
    return python_tick_us(scene, ticks)


def main():
    without, with_task = [], []
    for _ in range(5):
        without.append(median_tick_us(False))
        with_task.append(median_tick_us(True))
    a, b = statistics.median(without), statistics.median(with_task)
    print(f"channel_slu from Python: {a:.2f} us a tick; with a Python plane task {b:.2f} us")
    print(f"  the Python task: {b - a:.2f} us a tick")


if __name__ == "__main__":
    main()
