#!/usr/bin/env python3
"""The peer of tasks/panda_port.toml's tick: pink (differential IK on pinocchio) doing the
same kind of work on the same URDF, timed per step.

pink has no port (RCM) constraint; what it does here is what the issue names as the
comparison: a frame task on the tool frame (panda_link8 with the 250 mm tool offset), a
posture task, and the configuration and velocity limits, solved with daqp, one step =
build the QP, solve it, integrate. It prints the median and p99 per step over `STEPS`
steps after a warm-up, and the versions used.

Run (from the repository root; pin-pink and daqp from PyPI):

    python3 -m venv /tmp/pinkvenv && /tmp/pinkvenv/bin/pip install pin==4.1.0 pin-pink daqp
    /tmp/pinkvenv/bin/python framework/bench/scripts/pink_panda.py
"""

import os
import statistics
import sys
import time

import numpy as np
import pinocchio as pin
import pink
from pink import solve_ik
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask, PostureTask

HERE = os.path.dirname(os.path.abspath(__file__))
URDF = os.path.join(HERE, "..", "..", "..", "tests", "urdf", "panda.urdf")
STEPS = 2000
DT = 0.01


def main():
    model = pin.buildModelFromUrdf(URDF)
    data = model.createData()
    # The tool: 250 mm along panda_link8's z, as the scene's tip_translation.
    link8 = model.getFrameId("panda_link8")
    tool = pin.Frame(
        "tool",
        model.frames[link8].parentJoint,
        link8,
        model.frames[link8].placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.25])),
        pin.FrameType.OP_FRAME,
    )
    model.addFrame(tool)
    data = model.createData()
    q = pin.neutral(model)
    start = [2.892, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
    q[: len(start)] = start
    configuration = pink.Configuration(model, data, q)
    frame_task = FrameTask("tool", position_cost=1.0, orientation_cost=0.1)
    posture = PostureTask(cost=1e-3)
    frame_task.set_target_from_configuration(configuration)
    posture.set_target_from_configuration(configuration)
    limits = [ConfigurationLimit(model), VelocityLimit(model)]
    target0 = frame_task.transform_target_to_world.copy()
    times = []
    for k in range(STEPS + 200):
        phi = 2 * np.pi * k * DT / 4.0
        target = target0.copy()
        target.translation = target0.translation + 0.01 * np.array([np.cos(phi), np.sin(phi), 0.0])
        frame_task.set_target(target)
        t0 = time.perf_counter()
        v = solve_ik(configuration, [frame_task, posture], DT, solver="daqp", limits=limits)
        configuration.integrate_inplace(v, DT)
        t1 = time.perf_counter()
        if k >= 200:
            times.append(t1 - t0)
    times.sort()
    med = statistics.median(times) * 1e6
    p99 = times[int(0.99 * len(times))] * 1e6
    print(
        f"pink {pink.__version__} (pin {pin.__version__}, daqp): {STEPS} steps, "
        f"median {med:.1f} us, p99 {p99:.1f} us per step"
    )


if __name__ == "__main__":
    sys.exit(main())
