#!/usr/bin/env python3
"""A Fulcrum console over Zenoh: drives a run and prints its telemetry.

Needs the `eclipse-zenoh` package (python3 -m pip install eclipse-zenoh==1.10.2). Start a
run with the bridge, then the console:

    fulcrum-zenoh run tasks/teleop_slu_zenoh.toml
    python3 framework/zenoh/examples/console.py --connect tcp/127.0.0.1:7447 --scene teleop_slu_zenoh

Topics (JSON, SI; docs/teleop.md "A console over Zenoh"), under fulcrum/SCENE/:
  servo_cv        in   {"console": "me", "linear": [vx, vy, vz], "angular": [wx, wy, wz], "frame": "world", "clutch": false}
  take            in   {"console": "me"}: ask for the robot (granted when its holder is idle)
  set             in   {"task": "lump", "parameter": "radius", "value": "6 mm"}
  measured_cp     out  {"t", "tick", "position": [x, y, z], "rotation": [[...], [...], [...]]}
  measured_js     out  {"t", "tick", "name": [...], "position": [...]}
  operating_state out  {"state": "ENABLED" | "DISABLED" | "FAULT", "reason": "..."} on change, each second,
                       and at the end ("reason": "run ended: completed | fault | signal | ...")
  events          out  each set: {"applied": true, "tick", "result"} or {"applied": false, "reason"}

Without --check the console prints the gripper at 2 Hz while it moves it 2 mm along -y
and back, then watches until the run ends. With --check NAME it runs the checks the
tests use (tests/tests/zenoh_console.rs) and prints their measurements as one JSON line;
it asserts nothing itself: the test holds the tolerances.

Multicast and gossip scouting are off; the console connects to the endpoint given and
listens on none.
"""

import argparse
import json
import os
import sys
import threading
import time

try:
    import zenoh
except ImportError:
    sys.exit("console.py needs the eclipse-zenoh package: python3 -m pip install eclipse-zenoh==1.10.2")


class Console:
    """The run as seen from the console: the latest telemetry, and the ways to drive it."""

    def __init__(self, connect, scene, name=None, tool=None, session=None):
        # The name the bridge knows this console by: the first console to command holds
        # the robot; the others are refused until a `take`.
        self.name = name or f"console-{os.getpid()}"
        self.owns_session = session is None
        if session is None:
            conf = zenoh.Config()
            conf.insert_json5("mode", '"peer"')
            conf.insert_json5("connect/endpoints", json.dumps([connect]))
            conf.insert_json5("listen/endpoints", "[]")
            conf.insert_json5("scouting/multicast/enabled", "false")
            conf.insert_json5("scouting/gossip/enabled", "false")
            session = zenoh.open(conf)
        self.session = session
        self.connect, self.scene = connect, scene
        self.prefix = f"fulcrum/{scene}"
        # In a scene of several tools, a tool's commands and pose are under its own key.
        tool_key = self.prefix if tool is None else f"{self.prefix}/{tool}"
        self.lock = threading.Lock()
        self.cp = []  # (wall time, message)
        self.js = []
        self.states = []
        self.events = []
        self.subs = [
            self.session.declare_subscriber(f"{tool_key}/measured_cp", self._on(self.cp)),
            self.session.declare_subscriber(f"{self.prefix}/measured_js", self._on(self.js)),
            self.session.declare_subscriber(f"{self.prefix}/operating_state", self._on(self.states)),
            self.session.declare_subscriber(f"{self.prefix}/events", self._on(self.events)),
        ]
        self.servo_cv = self.session.declare_publisher(f"{tool_key}/servo_cv")
        self.set_pub = self.session.declare_publisher(f"{self.prefix}/set")
        self.take_pub = self.session.declare_publisher(f"{tool_key}/take")

    def _on(self, into):
        def callback(sample):
            msg = json.loads(sample.payload.to_string())
            with self.lock:
                into.append((time.monotonic(), msg))
        return callback

    def latest(self, what):
        with self.lock:
            return what[-1][1] if what else None

    def wait_for(self, what, pred, timeout, start=0):
        """The first message of `what` from index `start` on that `pred` accepts."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                for _, m in what[start:]:
                    if pred(m):
                        return m
            time.sleep(0.01)
        return None

    def drive(self, linear, angular, seconds, rate=50.0, **extra):
        """Publishes the twist at `rate` Hz for `seconds` (a master's stream)."""
        n = max(1, round(seconds * rate))
        t0 = time.monotonic()
        for k in range(n):
            self.servo_cv.put(json.dumps(
                {"console": self.name, "linear": linear, "angular": angular, "frame": "world", **extra}))
            # Absolute deadlines: the stream keeps its rate whatever a put costs.
            delay = t0 + (k + 1) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def set(self, task, parameter, value, raw=None, timeout=5.0):
        """Publishes a `set` and returns the answer on `events` (None: no answer)."""
        with self.lock:
            start = len(self.events)
        self.set_pub.put(raw if raw is not None else json.dumps({"task": task, "parameter": parameter, "value": value}))
        return self.wait_for(
            self.events,
            lambda m: raw is not None or (m.get("task") == task and m.get("parameter") == parameter),
            timeout,
            start,
        )

    def take(self, timeout=5.0):
        """Asks for the robot; returns the bridge's answer on `events` (None: no answer)."""
        with self.lock:
            start = len(self.events)
        self.take_pub.put(json.dumps({"console": self.name}))
        return self.wait_for(self.events, lambda m: m.get("take") == self.name, timeout, start)

    def close(self):
        for s in self.subs:
            s.undeclare()
        if self.owns_session:
            self.session.close()


def position(console):
    m = console.latest(console.cp)
    return m["position"] if m else None


def delta(a, b):
    return [y - x for x, y in zip(a, b)]


def check_teleop(c, timeout):
    """Rate, a 2 s twist, live changes good and bad, silence."""
    out = {}
    first = c.wait_for(c.cp, lambda m: True, 30.0)
    if first is None:
        return {"error": "no measured_cp within 30 s"}
    # measured_cp at the optimizer rate: the ticks received over one second of wall time.
    with c.lock:
        n0 = len(c.cp)
    time.sleep(1.0)
    with c.lock:
        window = [m for _, m in c.cp[n0:]]
    ticks = [m["tick"] for m in window]
    out["rate"] = {
        "messages": len(window),
        "t_span": window[-1]["t"] - window[0]["t"] if len(window) > 1 else 0.0,
        "missing_ticks": (ticks[-1] - ticks[0] + 1 - len(ticks)) if ticks else None,
    }
    js = c.latest(c.js)
    out["measured_js"] = {"names": js["name"] if js else None, "n": len(js["position"]) if js else 0}
    # The twist: 1 mm/s along -y for 2 s, then zero while the motion settles.
    p0 = position(c)
    c.drive([0.0, -1e-3, 0.0], [0.0, 0.0, 0.0], 2.0)
    c.drive([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.5)
    p1 = position(c)
    out["twist"] = {"commanded": [0.0, -2e-3, 0.0], "moved": delta(p0, p1)}
    # Live changes: one applied, and refusals that change nothing.
    out["set_good"] = c.set("lump", "radius", "6 mm")
    out["set_bad_unit"] = c.set("lump", "radius", "6 kg")
    out["set_bad_task"] = c.set("no_such_task", "radius", "6 mm")
    out["set_unreadable"] = c.set(None, None, None, raw="{not json")
    # Silence: +z at 1 mm/s, then nothing at all. The gripper stops one time-out later.
    c.drive([0.0, 0.0, 1e-3], [0.0, 0.0, 0.0], 0.5)
    s0 = position(c)
    time.sleep(timeout + 0.25)
    s1 = position(c)
    time.sleep(1.0)
    s2 = position(c)
    out["silence"] = {"timeout": timeout, "during_timeout": delta(s0, s1), "after": delta(s1, s2)}
    return out


def check_set_epsilon(c, _timeout):
    """The suture's epsilon changed live, and a bad value refused."""
    if c.wait_for(c.cp, lambda m: True, 30.0) is None:
        return {"error": "no measured_cp within 30 s"}
    return {
        "set_good": c.set("suture", "epsilon", "2e-4 mm"),
        "set_bad_unit": c.set("suture", "epsilon", "2e-4 kg"),
        "set_bad_range": c.set("suture", "epsilon", "-1 mm"),
    }


def check_two_consoles(c, timeout):
    """A second console is refused while the first holds the robot, and takes it over once
    the first is idle: A drives +x while B drives -x; then A goes silent and B takes it."""
    if c.wait_for(c.cp, lambda m: True, 30.0) is None:
        return {"error": "no measured_cp within 30 s"}
    b = Console(c.connect, c.scene, name=f"{c.name}-b")
    try:
        out = {}
        # A commands first (it holds the robot), then both stream at once.
        c.drive([1e-3, 0.0, 0.0], [0.0, 0.0, 0.0], 0.2)
        p0 = position(c)
        other = threading.Thread(target=b.drive, args=([-1e-3, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0))
        other.start()
        c.drive([1e-3, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0)
        other.join()
        c.drive([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.3)
        out["both"] = {"moved": delta(p0, position(c)), "a_alone": [1e-3 * 1.0, 0.0, 0.0]}
        with b.lock:
            out["b_refusals"] = [m for _, m in b.events if m.get("refused") == "servo_cv"]
        # B asks while A still streams: refused.
        worker = threading.Thread(target=c.drive, args=([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0))
        worker.start()
        time.sleep(0.3)
        out["take_while_commanding"] = b.take()
        worker.join()
        # A is silent now: after the time-out B may take the robot, and drives it.
        time.sleep(timeout + 0.2)
        out["take_when_idle"] = b.take()
        q0 = position(b)
        b.drive([0.0, 1e-3, 0.0], [0.0, 0.0, 0.0], 1.0)
        b.drive([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.3)
        out["after_take"] = {"moved": delta(q0, position(b))}
        return out
    finally:
        b.close()


def check_big_messages(c, _timeout):
    """A 10 MB `set`, a 6 MB array value and a 1 MB `servo_cv` cost the bridge nothing (the
    transport drops what is over its bound; the bridge refuses what is over its own), and a
    normal `set` after them is still answered."""
    if c.wait_for(c.cp, lambda m: True, 30.0) is None:
        return {"error": "no measured_cp within 30 s"}
    c.set_pub.put(json.dumps({"task": "lump", "parameter": "radius", "value": "x" * 10_000_000}))
    c.set_pub.put(json.dumps({"task": "lump", "parameter": "radius", "value": [1.0] * 1_500_000}))
    c.servo_cv.put(json.dumps({"console": c.name, "linear": [0, 0, 0], "angular": [0, 0, 0],
                               "pad": "z" * 1_000_000}))
    over = json.dumps({"task": "lump", "parameter": "radius", "value": "y" * 20_000})
    return {"over_bound": c.set(None, None, None, raw=over), "after": c.set("lump", "radius", "6 mm")}


def check_two_tools(c, timeout):
    """Two operators, one tool each (the scene's [input] tools = ["slu_l", "slu_r"]): the
    right one drives its tool, the left one is silent, then the other way round."""
    left = Console(c.connect, c.scene, name="left", tool="slu_l", session=c.session)
    right = Console(c.connect, c.scene, name="right", tool="slu_r", session=c.session)
    try:
        for k in (left, right):
            if k.wait_for(k.cp, lambda m: True, 30.0) is None:
                return {"error": "no measured_cp of a tool within 30 s"}
        out = {}
        l0, r0 = position(left), position(right)
        right.drive([-2e-3, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0)
        right.drive([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.5)
        l1, r1 = position(left), position(right)
        out["right_drives"] = {"left": delta(l0, l1), "right": delta(r0, r1)}
        left.drive([0.0, 1e-3, 0.0], [0.0, 0.0, 0.0], 1.0)
        left.drive([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.5)
        l2, r2 = position(left), position(right)
        out["left_drives"] = {"left": delta(l1, l2), "right": delta(r1, r2)}
        return out
    finally:
        left.close()
        right.close()


def check_watch(c, _timeout):
    """Only watch: the states come with the end of the run."""
    if c.wait_for(c.cp, lambda m: True, 30.0) is None:
        return {"error": "no measured_cp within 30 s"}
    return {}


def demo(c):
    if c.wait_for(c.cp, lambda m: True, 30.0) is None:
        sys.exit("no telemetry within 30 s: is the run up, and the endpoint right?")
    print("state:", c.latest(c.states))
    for direction in (-1e-3, 1e-3):
        for _ in range(4):
            c.drive([0.0, direction, 0.0], [0.0, 0.0, 0.0], 0.5)
            m = c.latest(c.cp)
            print(f"t = {m['t']:8.2f} s  gripper = " + " ".join(f"{x * 1e3:9.4f}" for x in m["position"]) + " mm")
    print("watching until the run ends (Ctrl-C to leave)")
    seen = 0
    while True:
        with c.lock:
            new = c.states[seen:]
            seen = len(c.states)
        for _, s in new:
            print("state:", s)
            if s["reason"].startswith("run ended"):
                return
        time.sleep(0.5)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the bridge's endpoint")
    ap.add_argument("--scene", required=True, help="the scene's [scene] name")
    ap.add_argument("--check", choices=["teleop", "set-epsilon", "watch", "two-consoles", "big-messages", "two-tools"],
                    help="run the tests' checks")
    ap.add_argument("--timeout", type=float, default=0.25, help="the scene's [input] timeout, s")
    a = ap.parse_args()
    c = Console(a.connect, a.scene)
    try:
        if a.check is None:
            demo(c)
            return
        checks = {"teleop": check_teleop, "set-epsilon": check_set_epsilon, "watch": check_watch,
                  "two-consoles": check_two_consoles, "big-messages": check_big_messages,
                  "two-tools": check_two_tools}[a.check]
        out = checks(c, a.timeout)
        # The test stops the run now; the console stays for the last operating states.
        print("checks done", flush=True)
        out["final_state"] = c.wait_for(c.states, lambda m: m["reason"].startswith("run ended"), 60.0)
        with c.lock:
            out["states"] = [m for _, m in c.states]
        print(json.dumps(out), flush=True)
    finally:
        c.close()


if __name__ == "__main__":
    main()
