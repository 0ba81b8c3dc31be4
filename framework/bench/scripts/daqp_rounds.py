#!/usr/bin/env python3
"""daqp-warm's own solve time on the corpus files, as framework/bench/peers.py measures it
(same adapter, imported from peers.py), in one round of REPS passes per file: median and
p99 of daqp's own `solve_time`, µs. For alternating rounds with our corpus bench (see
docs/benchmarks.md), from the repository's root:

    ~/.venvs/peers/bin/python framework/bench/scripts/daqp_rounds.py [REPS]
"""
import os
import sys

import numpy as np

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
reps = int(sys.argv[1]) if len(sys.argv) > 1 else 7
sys.path.insert(0, os.path.join(root, "framework", "bench"))
import peers  # noqa: E402

for f in ("slu", "rigid"):
    _, insts = peers.load(os.path.join(root, "tests", "qp-corpus", f"{f}_instances.json"))
    own = []
    for _ in range(reps):
        own += [o for (_, _, o) in peers.daqp_warm(insts)]
    print(f"daqp-warm own  {f:>6} {np.median(own):8.3f} {np.percentile(own, 99):8.3f}")
