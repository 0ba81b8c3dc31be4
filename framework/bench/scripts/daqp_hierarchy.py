#!/usr/bin/env python3
"""DAQP's hierarchical mode beside Fulcrum's levels, on the QPs of a scene's run.

    PYTHONPATH=<the fulcrum package> python framework/bench/scripts/daqp_hierarchy.py \
        tasks/bench/levels_3_dense.toml [ticks]

Each tick, Fulcrum's controller (the dense solver, levels below the first solved in the
directions the levels above leave free) gives ṡ; the same hierarchy goes to DAQP
(`daqp.solve(..., break_points=...)`): level 0 the hard rows (rate bounds, G ṡ ≥ h), then
each level's weighted objective rows as soft equalities `A_k ṡ = b_k`, H = I (the least
step among what the levels leave). Compared per level: the residual ½‖A_k ṡ − b_k‖² of
both answers, relative to max(1, Fulcrum's); and DAQP's own solve time. Levels that
Fulcrum did not solve (a level above fixed ṡ) are not passed to DAQP either (their rows
are not in the controller's QPs); they cannot change the answer.
"""
import sys
import time

import numpy as np
import daqp
import fulcrum


def hierarchy(ctl, levels):
    """(H, f, A, bupper, blower, sense, break_points) for DAQP from the level QPs."""
    qp0 = ctl.qp(0)
    n = len(qp0["lb"])
    g, h = np.asarray(qp0["G"]), np.asarray(qp0["h"])
    m_hard = len(h) - 2 * qp0["held_pairs"]
    rows, up, lo, sense, breaks = [], [], [], [], []
    # Simple bounds first (DAQP reads the first n bounds as bounds on x).
    lb = np.maximum(np.asarray(qp0["lb"]), -1e30)
    ub = np.minimum(np.asarray(qp0["ub"]), 1e30)
    up.extend(ub)
    lo.extend(lb)
    sense.extend([0] * n)
    for i in range(m_hard):
        if np.isfinite(h[i]):
            rows.append(g[i])
            up.append(1e30)
            lo.append(h[i])
            sense.append(0)
    breaks.append(len(up))
    for k in range(levels):
        q = ctl.qp(k)
        a, b = np.asarray(q["A"]), np.asarray(q["b"])
        for i in range(len(b)):
            rows.append(a[i])
            up.append(b[i])
            lo.append(b[i])
            sense.append(5)
        breaks.append(len(up))
    A = np.array(rows, dtype=float).reshape(-1, n)
    return (np.eye(n), np.zeros(n), A, np.array(up), np.array(lo),
            np.array(sense, dtype=np.intc), np.array(breaks, dtype=np.intc))


def main():
    scene_path = sys.argv[1]
    ticks = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    scene = fulcrum.load(scene_path)
    ctl = scene.controller(solver="dense")
    q = ctl.start.copy()
    dt = 0.01
    worst = {}
    daqp_us, fulcrum_us, failures = [], [], 0
    for _ in range(ticks):
        t0 = time.perf_counter()
        sdot = ctl.tick(q)
        fulcrum_us.append((time.perf_counter() - t0) * 1e6)
        levels = [l for l in ctl.explain()["levels"] if l["solved"]]
        H, f, A, bu, bl, sense, bp = hierarchy(ctl, len(levels))
        x, _, flag, info = daqp.solve(H, f, A, bu, bl, sense, break_points=bp)
        # 1: optimal; 2: optimal with soft constraints violated (a level not met).
        if flag not in (1, 2):
            failures += 1
            q = q + dt * sdot
            continue
        daqp_us.append(info["solve_time"] * 1e6)
        for k in range(len(levels)):
            qk = ctl.qp(k)
            a, b = np.asarray(qk["A"]), np.asarray(qk["b"])
            rf = 0.5 * np.sum((a @ sdot - b) ** 2)
            rd = 0.5 * np.sum((a @ x - b) ** 2)
            worst[k] = max(worst.get(k, 0.0), (rd - rf) / max(1.0, rf))
        q = q + dt * sdot
    print(f"{scene_path}: {ticks} ticks, DAQP failures {failures}")
    print(f"  DAQP solve median {np.median(daqp_us):.1f} us (its own timer); Fulcrum tick "
          f"through Python median {np.median(fulcrum_us):.1f} us (assembly and checks included)")
    for k, w in sorted(worst.items()):
        print(f"  level {k}: DAQP's residual minus Fulcrum's, worst {w:.2e} of max(1, Fulcrum's)"
              " (> 0: Fulcrum's is lower)")


if __name__ == "__main__":
    main()
