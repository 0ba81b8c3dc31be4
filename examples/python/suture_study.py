"""A notebook-style study, cell by cell: the paper's suture run (tasks/suture_slu.toml)
swept over the needle's rotation speed ω, then one run stepped from Python (θ6 against
time), and a figure of both (matplotlib, if installed; else the numbers are printed). Run from the repository's root:

    python examples/python/suture_study.py [--out runs/suture_study] [--no-plot]
"""

import argparse
import pathlib

import numpy as np

import fulcrum

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = ROOT / "tasks" / "suture_slu.toml"


def sweep_omega(out, omegas=("0.5 deg/s", "1 deg/s", "2 deg/s", "4 deg/s"), duration=2.0):
    """# Cell 1: one run per ω, through the CLI's lifecycle, in two local processes."""
    table = fulcrum.sweep(SCENE, {"suture.omega": list(omegas)}, out=out, duration=duration)
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    for r in rows:
        print(f"  omega {r['suture.omega']:>9}: rotation {r['rotation_deg']:.6f} deg, "
              f"centre drift {r['max_drift_m']:.2e} m, {r['solved']} ticks solved")
    return rows


def stepped_run(ticks=300):
    """# Cell 2: the same scene stepped from Python: θ6 against time."""
    ctl = fulcrum.load(SCENE).controller()
    q = ctl.start.copy()
    t, theta6 = [], []
    i6 = ctl.joints.index("theta6")
    for k in range(ticks):
        q = q + ctl.tick(q) * ctl.dt
        t.append((k + 1) * ctl.dt)
        theta6.append(q[i6])
    return np.array(t), np.degrees(theta6)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/suture_study")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args()
    rows = sweep_omega(args.out)
    t, theta6 = stepped_run()
    print(f"  stepped: theta6 {theta6[-1]:.4f} deg after {t[-1]:.2f} s")
    if args.no_plot:
        return rows, (t, theta6)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("  (matplotlib is not installed: no figure; pip install matplotlib)")
        return rows, (t, theta6)
    # Cell 3: the figure.
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    omegas = [float(r["suture.omega"].split()[0]) for r in rows]
    a.plot(omegas, [r["rotation_deg"] for r in rows], "o-")
    a.set_xlabel("ω (deg/s)")
    a.set_ylabel("rotation after 2 s (deg)")
    b.plot(t, theta6)
    b.set_xlabel("t (s)")
    b.set_ylabel("θ6 (deg)")
    fig.tight_layout()
    path = pathlib.Path(args.out) / "suture_study.png"
    fig.savefig(path, dpi=120)
    print(f"  wrote {path}")
    return rows, (t, theta6)


if __name__ == "__main__":
    main()
