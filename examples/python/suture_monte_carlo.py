"""A Monte Carlo study, notebook-style: how far the suture's centre truly drifts when the
controller of tasks/suture_slu.toml sees the robot through encoders (quantized, noisy)
and through a calibration that is slightly wrong (each joint's zero off, the SLU's length
and pitch radius not the model's), over 1,000 runs.

The controller holds the centre it believes in within epsilon = 1e-4 mm; the truth is
the same chain at the true joint positions (``scene.kinematics()``). Each run steps
``scene.controller()`` from this file's own simulator (ideal joint tracking; the
encoder and the calibration are the error sources) with its noise drawn from its seed,
and ``fulcrum.sweep`` runs the 1,000 of them in local processes or on Ray. Run from the
repository's root:

    python examples/python/suture_monte_carlo.py [--runs-per-level 250] [--executor ray]
        [--duration 90] [--out runs/suture_monte_carlo] [--no-plot]

The figures this gives are in docs/python.md ("A Monte Carlo study").
"""

import argparse
import math
import pathlib
import time

import numpy as np

import fulcrum

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENE = ROOT / "tasks" / "suture_slu.toml"

# The encoders of plugins/sim_motor's defaults: 2000 counts per motor revolution, a
# 100:1 gearhead on the angular joints, a 2 mm lead screw on the linear ones.
COUNTS_PER_REV = 2000
GEAR_RATIO = 100.0
SCREW_LEAD_M = 2e-3


def resolution(joints):
    """One encoder count in each joint's unit (rad or m)."""
    return np.array(
        [
            SCREW_LEAD_M / COUNTS_PER_REV
            if j["unit"] == "m"
            else 2 * math.pi / (COUNTS_PER_REV * GEAR_RATIO)
            for j in joints
        ]
    )


def rotation_about_z_deg(r0, r):
    """The rotation from r0 to r about r0's z axis, degrees (as the summary's)."""
    d = r0.T @ r
    return math.degrees(math.atan2(d[1, 0], d[0, 0]))


# The SLU of tasks/suture_slu.toml as its scene writes it (the controller's model).
SLU_LENGTH_MM = 45.0
SLU_PITCH_RADIUS_MM = 10.0


def suture_under_error(
    scene,
    seed,
    out=None,
    duration=None,
    noise_counts=0.5,
    zero_error_deg=0.05,
    zero_error_mm=0.05,
    length_error_mm=0.1,
    radius_error_mm=0.05,
    encoder=True,
    frame="gripper",
):
    """# Cell 1: one run under encoder noise and calibration error.

    Calibration error, drawn once per run from the seed: each joint's zero is off
    (N(0, zero_error_deg) on angular joints, N(0, zero_error_mm) on linear ones), and the
    true SLU's length and pitch radius differ from the model's (N(0, length_error_mm),
    N(0, radius_error_mm)): the truth is the scene with those robot parameters
    (``with_parameters({"robot.slu.length": ...})``), the controller keeps the model.
    Encoder noise, each tick: the controller sees ``round(q + zero + n)`` in counts, n
    N(0, noise_counts) counts (``encoder=False``: no counts, no noise). The true joints
    start where the encoders read the scene's start and follow the commanded rates
    exactly. Returns the row: the true and the believed drift of the suture centre (m),
    the true rotation about the start z axis (deg), the ticks solved."""
    rng = np.random.default_rng(seed)
    ctl = scene.controller()
    joints = scene.joints
    linear = np.array([j["unit"] == "m" for j in joints])
    count = resolution(joints)
    sigma = np.where(linear, zero_error_mm * 1e-3, math.radians(zero_error_deg))
    zero = rng.standard_normal(len(joints)) * sigma
    length, radius = (float(e) for e in rng.standard_normal(2) * [length_error_mm, radius_error_mm])
    model = scene.kinematics()
    truth = scene.with_parameters(
        {
            "robot.slu.length": f"{SLU_LENGTH_MM + length!r} mm",
            "robot.slu.pitch_radius": f"{SLU_PITCH_RADIUS_MM + radius!r} mm",
        }
    ).kinematics()

    def measure(q):
        seen = q + zero
        if not encoder:
            return seen
        noise = rng.standard_normal(len(q)) * noise_counts
        return np.round(seen / count + noise) * count

    ticks = round((duration if duration is not None else 90.0) / ctl.dt)
    q = ctl.start - zero
    t0 = truth.pose(q, frame)
    believed0 = None
    true_drift = believed_drift = 0.0
    solved = 0
    for _ in range(ticks):
        seen = measure(q)
        qdot = ctl.tick(seen)
        solved += ctl.status == "Solved"
        believed = model.pose(seen, frame)[:3, 3].copy()
        if believed0 is None:
            believed0 = believed
        believed_drift = max(believed_drift, float(np.linalg.norm(believed - believed0)))
        q = q + qdot * ctl.dt
        drift = np.linalg.norm(truth.pose(q, frame)[:3, 3] - t0[:3, 3])
        true_drift = max(true_drift, float(drift))
    t_end = truth.pose(q, frame)
    return {
        "max_true_drift_m": true_drift,
        "max_believed_drift_m": believed_drift,
        "rotation_deg": rotation_about_z_deg(t0[:3, :3], t_end[:3, :3]),
        "solved": solved,
        "ticks": ticks,
    }


def study(out, levels=(0.0, 0.1, 0.3, 1.0), runs_per_level=250, duration=90.0,
          executor="process", workers=None):
    """# Cell 2: 4 encoder-noise levels x 250 seeds = 1,000 runs, every run with its own
    calibration error (the study's defaults), in processes or on Ray."""
    rows = fulcrum.sweep(
        SCENE,
        {"noise_counts": list(levels)},
        out=out,
        duration=duration,
        executor=executor,
        workers=workers,
        seeds=runs_per_level,
        study=suture_under_error,
    )
    return rows.to_dict("records") if hasattr(rows, "to_dict") else rows


def summarize(rows):
    """# Cell 3: the drift's distribution per noise level."""
    by_level = {}
    for r in rows:
        by_level.setdefault(r["noise_counts"], []).append(r)
    table = []
    for level, rs in sorted(by_level.items()):
        d = np.array([r["max_true_drift_m"] for r in rs]) * 1e3
        b = np.array([r["max_believed_drift_m"] for r in rs]) * 1e3
        t = {
            "noise_counts": level,
            "runs": len(rs),
            "true_drift_mm_p50": float(np.percentile(d, 50)),
            "true_drift_mm_p95": float(np.percentile(d, 95)),
            "true_drift_mm_max": float(d.max()),
            "believed_drift_mm_max": float(b.max()),
            "solved_all": all(r["solved"] == r["ticks"] for r in rs),
        }
        table.append(t)
        print(
            f"  noise {level:4.2f} counts: true drift p50 {t['true_drift_mm_p50']:.2e} mm, "
            f"p95 {t['true_drift_mm_p95']:.2e} mm, max {t['true_drift_mm_max']:.2e} mm; "
            f"believed max {t['believed_drift_mm_max']:.2e} mm; every tick solved: "
            f"{t['solved_all']}"
        )
    return by_level, table


def plot(by_level, path):
    """# Cell 4: the figure (matplotlib, if installed)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("  (matplotlib is not installed: no figure; pip install matplotlib)")
        return None
    levels = sorted(by_level)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.boxplot(
        [[max(r["max_true_drift_m"] * 1e3, 1e-14) for r in by_level[k]] for k in levels],
        tick_labels=[f"{k:g}" for k in levels],
    )
    ax.axhline(1e-4, color="grey", linestyle="--", linewidth=1)
    ax.text(0.6, 1.3e-4, "epsilon = 1e-4 mm", color="grey", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("encoder noise, std (counts)")
    ax.set_ylabel("true suture-centre drift (mm)")
    runs = sum(len(v) for v in by_level.values())
    ax.set_title(f"{runs} runs, each with its own calibration error", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"  wrote {path}")
    return path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/suture_monte_carlo")
    ap.add_argument("--runs-per-level", type=int, default=250)
    ap.add_argument("--duration", type=float, default=90.0)
    ap.add_argument("--executor", default="process", choices=["process", "ray"])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args()
    wall = time.perf_counter()
    rows = study(args.out, runs_per_level=args.runs_per_level, duration=args.duration,
                 executor=args.executor, workers=args.workers)
    print(f"  {len(rows)} runs in {time.perf_counter() - wall:.1f} s ({args.executor})")
    by_level, _ = summarize(rows)
    if not args.no_plot:
        plot(by_level, pathlib.Path(args.out) / "suture_monte_carlo.png")
    return rows


if __name__ == "__main__":
    main()
