"""Flatten a corpus file (tests/qp-corpus, its format in docs/qp-format.md) for harness.c:
header (count, n, m, m_gen) as int32, then per instance P, q, G[:m_gen],
bupper = [ub; 1e30], blower = [lb; h[:m_gen]], x_ref as float64 (daqp's
layout, as peers.py builds it). Usage: python3 dump.py FILE.json OUT.bin"""
import json, sys, struct, numpy as np
d = json.load(open(sys.argv[1]))
ins = d["instances"]
out = open(sys.argv[2], "wb")
I0 = ins[0]; n = len(I0["q"]); m = len(I0["h"]); mg = I0["m_gen"]
out.write(struct.pack("iii i", len(ins), n, m, mg))
for I in ins:
    G = np.array(I["G"]); h = np.array(I["h"])
    bu = np.concatenate([I["ub"], np.full(mg, 1e30)])
    bl = np.concatenate([I["lb"], h[:mg]])
    for arr in (np.array(I["P"]).ravel(), np.array(I["q"]), G[:mg].ravel(), bu, bl, np.array(I["x_ref"])):
        out.write(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
