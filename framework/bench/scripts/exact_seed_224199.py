#!/usr/bin/env python3
"""The exact lexicographic optimum of the random hierarchy of seed 224199, in rationals.

    python3 framework/bench/scripts/exact_seed_224199.py

No dependency beyond the standard library. The data are the hierarchy as
`FULCRUM_HIERARCHY_SEED=224199 target/release/examples/differential --instances 0
--no-save --hierarchies 1 --first-hierarchy 224199` prints it (every level's objective
rows A, b; the hard rows G x >= h, which hold at every level; no bounds), each float
taken exactly. Level 0's A is 4 x 4 of rank 3: its optimum is the part of a line that the
hard rows leave, and the levels below choose along it. The script finds level 0's optimum
by trying every active set of the hard rows (KKT: feasible, multipliers >= 0), the line's
direction (A's null vector), the interval of the line the rows allow, and then level 1's
minimizer on that interval, and prints every level's exact value there
(docs/dense-qp.md, "Checked": the reference was within 1.8e-12 of it, the controller
5.5e-8 below before `singular_held_above`).
"""
from fractions import Fraction as F
from itertools import combinations


def fr(v):
    return [F(x) for x in v]


LEVELS = [
    ([fr([-1.75, 0.125, 1.625, 0.5]), fr([-0.75, 0, 1.25, -1.625]),
      fr([-1.375, 0, 1.5, -0.75]), fr([0.375, 0, -0.625, 0.8125])],
     fr([0.125, -1.25, -0.625, 0.125])),
    ([fr([1.25, 0.75, -2, -0.25])], fr([0.875])),
    ([fr([0.25, -1.875, -0.375, -1.625]), fr([0.625, -1.625, -0.5, -0.75]),
      fr([1, -0.75, -0.625, -1.25])], fr([1.75, 0.875, -1.0])),
    ([fr([-0.25, 2, 1.625, -0.5])], fr([-1.25])),
]
G = [fr([1, 0.375, 0.75, -1.625]), fr([1.375, -0.125, 0.5, 1.375]),
     fr([-2, -1.625, -1, -0.625]), fr([2, 0.125, 0.375, 1.375])]
H = fr([0.265625, -4.292500132534414, 3.140625, -4.421875])
N = 4


def dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def value(level, x):
    a, b = LEVELS[level]
    return sum((dot(r, x) - bb) ** 2 for r, bb in zip(a, b)) / 2


def solve(m, r):
    """Gauss-Jordan on the square system m y = r; None if singular."""
    k = len(m)
    m = [row[:] + [r[i]] for i, row in enumerate(m)]
    for c in range(k):
        p = next((i for i in range(c, k) if m[i][c] != 0), None)
        if p is None:
            return None
        m[c], m[p] = m[p], m[c]
        for i in range(k):
            if i != c and m[i][c] != 0:
                f = m[i][c] / m[c][c]
                m[i] = [a - f * b for a, b in zip(m[i], m[c])]
    return [m[i][k] / m[i][i] for i in range(k)]


def level0_optimum():
    """A KKT point of level 0: min ½‖A x − b‖² subject to G x ≥ h."""
    a, b = LEVELS[0]
    p = [[sum(r[i] * r[j] for r in a) for j in range(N)] for i in range(N)]
    q = [sum(r[i] * bb for r, bb in zip(a, b)) for i in range(N)]
    for size in range(len(G) + 1):
        for act in combinations(range(len(G)), size):
            m = [p[i][:] + [-G[k][i] for k in act] for i in range(N)]
            m += [G[k][:] + [F(0)] * size for k in act]
            sol = solve(m, q + [H[k] for k in act])
            if sol is None:
                continue
            x, u = sol[:N], sol[N:]
            if all(v >= 0 for v in u) and all(dot(g, x) >= h for g, h in zip(G, H)):
                return x
    raise SystemExit("no KKT point of level 0")


def null_vector(a):
    m = [r[:] for r in a]
    pivots, row = [], 0
    for c in range(N):
        p = next((i for i in range(row, len(m)) if m[i][c] != 0), None)
        if p is None:
            continue
        m[row], m[p] = m[p], m[row]
        m[row] = [v / m[row][c] for v in m[row]]
        for i in range(len(m)):
            if i != row and m[i][c] != 0:
                f = m[i][c]
                m[i] = [v - f * w for v, w in zip(m[i], m[row])]
        pivots.append(c)
        row += 1
    free = [c for c in range(N) if c not in pivots]
    assert len(free) == 1, "level 0 is expected to have rank 3"
    v = [F(0)] * N
    v[free[0]] = F(1)
    for i, c in enumerate(pivots):
        v[c] = -m[i][free[0]]
    return v


def main():
    x0 = level0_optimum()
    v = null_vector(LEVELS[0][0])
    lo, hi = None, None
    for g, h in zip(G, H):
        gv, slack = dot(g, v), dot(g, x0) - h
        if gv > 0:
            lo = -slack / gv if lo is None else max(lo, -slack / gv)
        elif gv < 0:
            hi = -slack / gv if hi is None else min(hi, -slack / gv)
    a1, b1 = LEVELS[1]
    t = -sum((dot(r, x0) - bb) * dot(r, v) for r, bb in zip(a1, b1)) / sum(
        dot(r, v) ** 2 for r in a1)
    if lo is not None:
        t = max(t, lo)
    if hi is not None:
        t = min(t, hi)
    x = [a + t * w for a, w in zip(x0, v)]
    print("the line of level 0's optima: x0 + t v, t in [%s, %s]" % (
        lo if lo is None else float(lo), hi if hi is None else float(hi)))
    print("lexicographic point:", [float(c) for c in x], "(t = %s)" % float(t))
    for k in range(len(LEVELS)):
        print("level %d: exact value %r" % (k, float(value(k, x))))


if __name__ == "__main__":
    main()
