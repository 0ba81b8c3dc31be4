#!/usr/bin/env python3
"""Writes the operators' recorded sessions: channel_push.csv for
tasks/teleop_slu_recorded.toml and two_slu_push.csv for tasks/two_slu_teleop_recorded.toml.

Columns t,vx,vy,vz,wx,wy,wz,clutch (s, m/s, rad/s, world frame; clutch 1 = open), one
command every 20 ms (a 50 Hz master), in phases that exercise what a surgeon does and
what the runtime must hold against:

  0-3 s    reach +x at 2 mm/s (towards the lump: the fixture binds)
  3-4 s    clutch open (the operator repositions the master): hold
  4-6 s    -y at 1.5 mm/s and a roll about world z at 5 deg/s
  6-6.5 s  nothing sent (a silence longer than the 100 ms time-out): hold
  6.5-9 s  a burst at 20 mm/s along +x, ten times the reach speed, into the lump
  9-9.1 s  NaN from a faulty master: refused, hold
  9.1-12 s +z at 2 mm/s (back out of the channel)

two_slu_push.csv drives the right tool of two in one throat (the left one sutures):

  0-2 s    reach -x at 2 mm/s, towards the left tool
  2-4 s    a burst at 20 mm/s along -x, ten times the reach speed, into the left tool
           (the clearance between the tools refuses it)
  4-7 s    a burst at 20 mm/s along +x, through the channel wall (the throat refuses it)
  7-8 s    nothing sent: hold

two_operators.csv drives both tools of tasks/two_slu_two_operators.toml, a `tool` column
naming each row's (the scene's `[input] tools`), each at 50 Hz:

  slu_l  0-2 s +x at 5 mm/s (towards the right tool); 2-2.1 s NaN (a faulty master:
         refused, the left tool holds, the right goes on); 2.1-4 s +y at 2 mm/s
  slu_r  0-4 s -x at 5 mm/s (towards the left tool: the clearance stops both)

Run it from this folder: python3 generate.py
"""

import math

ROWS = []
dt = 0.02


def phase(t0, t1, twist, clutch=0):
    k = 0
    while True:
        t = round(t0 + k * dt, 6)
        if t >= t1 - 1e-9:
            break
        ROWS.append((t, *twist, clutch))
        k += 1


mm, deg = 1e-3, math.pi / 180
phase(0.0, 3.0, (2 * mm, 0, 0, 0, 0, 0))
phase(3.0, 4.0, (2 * mm, 0, 0, 0, 0, 0), clutch=1)
phase(4.0, 6.0, (0, -1.5 * mm, 0, 0, 0, 5 * deg))
# 6.0-6.5 s: silence (no rows)
phase(6.5, 9.0, (20 * mm, 0, 0, 0, 0, 0))
phase(9.0, 9.1, (float("nan"), 0, 0, 0, 0, 0))
phase(9.1, 12.0, (0, 0, 2 * mm, 0, 0, 0))



def write(name):
    with open(name, "w") as f:
        f.write("t,vx,vy,vz,wx,wy,wz,clutch\n")
        for r in ROWS:
            f.write(",".join(repr(x) if isinstance(x, float) else str(x) for x in r) + "\n")
    print(f"wrote {name}: {len(ROWS)} commands")
    ROWS.clear()


write("channel_push.csv")

phase(0.0, 2.0, (-2 * mm, 0, 0, 0, 0, 0))
phase(2.0, 4.0, (-20 * mm, 0, 0, 0, 0, 0))
phase(4.0, 7.0, (20 * mm, 0, 0, 0, 0, 0))
write("two_slu_push.csv")

phase(0.0, 2.0, (5 * mm, 0, 0, 0, 0, 0))
phase(2.0, 2.1, (float("nan"), 0, 0, 0, 0, 0))
phase(2.1, 4.0, (0, 2 * mm, 0, 0, 0, 0))
left = [r + ("slu_l",) for r in ROWS]
ROWS.clear()
phase(0.0, 4.0, (-5 * mm, 0, 0, 0, 0, 0))
right = [r + ("slu_r",) for r in ROWS]
ROWS.clear()
ROWS.extend(sorted(left + right, key=lambda r: (r[0], r[-1])))
with open("two_operators.csv", "w") as f:
    f.write("t,vx,vy,vz,wx,wy,wz,clutch,tool\n")
    for r in ROWS:
        f.write(",".join(repr(x) if isinstance(x, float) else str(x) for x in r) + "\n")
print(f"wrote two_operators.csv: {len(ROWS)} commands")
ROWS.clear()
