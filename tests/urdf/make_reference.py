#!/usr/bin/env python3
"""Reference kinematics for the `fulcrum-robot-urdf` tests, computed by pinocchio.

Writes tests/urdf/reference/{panda,ur5}.json: for 25 random states of each chain
(uniform within the joint limits, numpy default_rng with a fixed seed), the tip link's
position, rotation (3x3, row-major) and 6 x n Jacobian [v; w] in the base frame, v being
the velocity of the tip frame's origin (pinocchio LOCAL_WORLD_ALIGNED), columns in chain
order. Joints off the base->tip chain (the Panda's fingers) stay at their neutral value.
Numbers are written with repr (shortest round-trip form: the exact double).

And tests/urdf/reference/dual_panda.json, a tree: tests/urdf/dual_panda.urdf (two Pandas
on one torso, made by tests/urdf/make_dual_panda.py) as tasks/dual_panda.toml splits it,
three chains from the root: base_link -> torso, torso -> left_panda_link8 and torso ->
right_panda_link8. For 25 random states of all 15 joints (the torso's, then the left
arm's, then the right arm's; uniform within limits, a fixed seed), each tool link's
world position, rotation (row-major) and 6 x 15 world Jacobian [v; w]
(LOCAL_WORLD_ALIGNED), columns named by joint: the torso's column is in both.

Made with pin 4.1.0 and numpy 2.4.6 (PyPI). To rerun, from the repository root:

    python3 -m venv /tmp/pinvenv && /tmp/pinvenv/bin/pip install pin==4.1.0 numpy
    /tmp/pinvenv/bin/python tests/urdf/make_reference.py

The Rust side is robots/urdf/tests/pinocchio.rs and tests/tests/urdf.rs.
"""

import json
import os
import sys

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
STATES = 25

# (output name, URDF file, base link, tip link, seed)
ROBOTS = [
    ("panda", "panda.urdf", "panda_link0", "panda_link8", 20250601),
    ("ur5", "ur5_robot.urdf", "base_link", "tool0", 20250602),
]


def body_frame(model, link):
    fid = model.getFrameId(link, pin.FrameType.BODY)
    if fid >= len(model.frames):
        sys.exit(f"no link {link!r} in the model")
    return fid


def chain_joints(model, base, tip):
    """Joint ids from base to tip: the tip's supporting joints below the base's."""
    tip_joint = model.frames[body_frame(model, tip)].parentJoint
    base_joint = model.frames[body_frame(model, base)].parentJoint
    support = list(model.supports[tip_joint])
    if base_joint not in support:
        sys.exit(f"{base} is not an ancestor of {tip}")
    # The base must be fixed to the world, so that its pose does not depend on q.
    if base_joint != 0:
        sys.exit(f"{base} moves with the joints; this script wants a fixed base")
    return [j for j in support[support.index(base_joint) + 1:]]


def random_q(model, joints, rng):
    """A random configuration: chain joints uniform within limits, others neutral."""
    q = pin.neutral(model)
    values = []
    for j in joints:
        jm = model.joints[j]
        if jm.nq != 1:
            sys.exit(f"joint {model.names[j]} has nq = {jm.nq}; only 1-dof joints here")
        lo = model.lowerPositionLimit[jm.idx_q]
        hi = model.upperPositionLimit[jm.idx_q]
        v = rng.uniform(lo, hi)
        q[jm.idx_q] = v
        values.append(float(v))
    return q, values


def reference(name, urdf, base, tip, seed):
    model = pin.buildModelFromUrdf(os.path.join(HERE, urdf))
    data = model.createData()
    joints = chain_joints(model, base, tip)
    fb, ft = body_frame(model, base), body_frame(model, tip)
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(STATES):
        q, qs = random_q(model, joints, rng)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        # Relative to the base (identity in the world for both robots; kept general).
        ob = data.oMf[fb]
        rb = ob.rotation.T
        ot = data.oMf[ft]
        p = rb @ (ot.translation - ob.translation)
        r = rb @ ot.rotation
        jw = pin.computeFrameJacobian(model, data, q, ft, pin.LOCAL_WORLD_ALIGNED)
        cols = [model.joints[j].idx_v for j in joints]
        jb = np.vstack([rb @ jw[:3, cols], rb @ jw[3:, cols]])
        states.append(
            {
                "q": qs,
                "position": [float(x) for x in p],
                "rotation": [float(x) for x in r.reshape(-1)],
                "jacobian_rows": [[float(x) for x in row] for row in jb],
            }
        )
    out = {
        "generator": "tests/urdf/make_reference.py",
        "pin_version": pin.__version__,
        "urdf": f"tests/urdf/{urdf}",
        "base": base,
        "tip": tip,
        "seed": seed,
        "base_pose_in_world": {
            "translation": [float(x) for x in data.oMf[fb].translation],
            "rotation": [float(x) for x in data.oMf[fb].rotation.reshape(-1)],
        },
        "joints": [model.names[j] for j in joints],
        "states": states,
    }
    path = os.path.join(HERE, "reference", f"{name}.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"{path}: {len(states)} states, joints {out['joints']}")


# (output name, URDF file, root link, [(robot, base link, tip link)], tool links, seed)
TREES = [
    (
        "dual_panda",
        "dual_panda.urdf",
        "base_link",
        [
            ("torso", "base_link", "torso"),
            ("left", "torso", "left_panda_link8"),
            ("right", "torso", "right_panda_link8"),
        ],
        ["left_panda_link8", "right_panda_link8"],
        20250603,
    ),
]


def tree_reference(name, urdf, root, robots, tools, seed):
    model = pin.buildModelFromUrdf(os.path.join(HERE, urdf))
    data = model.createData()
    fr = body_frame(model, root)
    if model.frames[fr].parentJoint != 0:
        sys.exit(f"{root} moves with the joints; this script wants a fixed root")
    # The state: every robot's joints in scene order, each robot's chain from its base
    # (a robot's base is an earlier robot's tip, so its chain is only its own joints).
    joints = []
    robot_joints = []
    for _, base, tip in robots:
        below = set(model.supports[model.frames[body_frame(model, base)].parentJoint])
        tip_joint = model.frames[body_frame(model, tip)].parentJoint
        own = [j for j in model.supports[tip_joint] if j != 0 and j not in below]
        robot_joints.append([model.names[j] for j in own])
        joints.extend(own)
    if len(set(joints)) != len(joints):
        sys.exit("a joint is in two robots' chains")
    cols = [model.joints[j].idx_v for j in joints]
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(STATES):
        q, qs = random_q(model, joints, rng)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        # The root's pose is the world's (identity here; kept general).
        ob = data.oMf[fr]
        rb = ob.rotation.T
        out_tools = []
        for tool in tools:
            ft = body_frame(model, tool)
            ot = data.oMf[ft]
            jw = pin.computeFrameJacobian(model, data, q, ft, pin.LOCAL_WORLD_ALIGNED)
            jb = np.vstack([rb @ jw[:3, cols], rb @ jw[3:, cols]])
            out_tools.append(
                {
                    "frame": tool,
                    "position": [float(x) for x in rb @ (ot.translation - ob.translation)],
                    "rotation": [float(x) for x in (rb @ ot.rotation).reshape(-1)],
                    "jacobian_rows": [[float(x) for x in row] for row in jb],
                }
            )
        states.append({"q": qs, "tools": out_tools})
    out = {
        "generator": "tests/urdf/make_reference.py",
        "pin_version": pin.__version__,
        "urdf": f"tests/urdf/{urdf}",
        "root": root,
        "robots": [
            {"name": r, "base": b, "tip": t, "joints": js}
            for (r, b, t), js in zip(robots, robot_joints)
        ],
        "tools": tools,
        "seed": seed,
        "root_pose_in_world": {
            "translation": [float(x) for x in data.oMf[fr].translation],
            "rotation": [float(x) for x in data.oMf[fr].rotation.reshape(-1)],
        },
        "joints": [model.names[j] for j in joints],
        "states": states,
    }
    path = os.path.join(HERE, "reference", f"{name}.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"{path}: {len(states)} states, tools {tools}, joints {out['joints']}")


def main():
    for r in ROBOTS:
        reference(*r)
    for t in TREES:
        tree_reference(*t)


if __name__ == "__main__":
    main()
