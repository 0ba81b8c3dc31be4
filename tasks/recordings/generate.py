#!/usr/bin/env python3
"""Writes channel_push.csv: an operator's recorded session for tasks/teleop_slu_recorded.toml.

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

with open("channel_push.csv", "w") as f:
    f.write("t,vx,vy,vz,wx,wy,wz,clutch\n")
    for r in ROWS:
        f.write(",".join(repr(x) if isinstance(x, float) else str(x) for x in r) + "\n")
print(f"wrote channel_push.csv: {len(ROWS)} commands")
