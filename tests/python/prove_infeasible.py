#!/usr/bin/env python3
"""Proves a QP file's constraints infeasible in exact arithmetic, or says it cannot.

Usage: prove_infeasible.py QPFILE [INSTANCE]   (numpy and scipy needed: not a CI test,
a tool for a finding; docs/dense-qp.md, "Open findings")

For the general rows G x >= h (the first m_gen rows of the file's G) and the box
lb <= x <= ub, a phase-1 LP (HiGHS) maximises t subject to G x - t >= h. When t* < 0 its
duals y >= 0 give a Farkas-type proof, checked with Python's Fractions from the file's
floats exactly: for every x in the box, y^T G x <= max over the box of (G^T y) . x, so if
y^T h exceeds that maximum, no x satisfies G x >= h. Prints t*, the rows of the proof, and
the two exact figures.
"""

import json
import sys
from fractions import Fraction as F

import numpy as np
from scipy.optimize import linprog

path = sys.argv[1]
k = int(sys.argv[2]) if len(sys.argv) > 2 else 0
inst = json.load(open(path))["instances"][k]
G, h = np.array(inst["G"]), np.array(inst["h"])
lb, ub = np.array(inst["lb"]), np.array(inst["ub"])
mg = inst["m_gen"]
G, h = G[:mg], h[:mg]
n = G.shape[1]
if not (np.isfinite(lb).all() and np.isfinite(ub).all()):
    sys.exit("the box is not finite: this proof needs every bound")
c = np.zeros(n + 1)
c[-1] = -1.0
res = linprog(
    c,
    A_ub=np.hstack([-G, np.ones((mg, 1))]),
    b_ub=-h,
    bounds=[(lb[j], ub[j]) for j in range(n)] + [(None, 1.0)],
    method="highs",
    options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
)
t = res.x[-1]
print(f"phase-1 LP: max t = {t:.6e} (t < 0: no x satisfies every row)")
y = np.maximum(-res.ineqlin.marginals, 0.0)
rows = [i for i in range(mg) if y[i] > 0]
print("proof rows:", rows, "multipliers:", [float(y[i]) for i in rows])
Y = [F(float(v)) for v in y]
gty = [sum(Y[i] * F(float(G[i, j])) for i in rows) for j in range(n)]
yh = sum(Y[i] * F(float(h[i])) for i in rows)
box = sum(max(gty[j] * F(float(lb[j])), gty[j] * F(float(ub[j]))) for j in range(n))
print(f"exact: y.h = {float(yh):.6e}, max over the box of (G^T y).x = {float(box):.6e}")
if yh > box:
    print("INFEASIBLE: proven in exact arithmetic")
else:
    print("not proven: the certificate does not separate (the QP may be feasible)")
    sys.exit(1)
