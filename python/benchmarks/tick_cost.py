"""The cost of one optimizer tick from Python (`Controller.tick`, numpy in and out) against
the native tick of the same scene (`fulcrum bench SCENE --json`), in one run, alternating
rounds so that both see the same machine. Build both in release first:

    cargo build --release && cargo build --release -p fulcrum-python
    PYTHONPATH=<a folder with fulcrum/ and its _fulcrum.abi3.so> \
        python python/benchmarks/tick_cost.py target/release/fulcrum tasks/suture_slu.toml

Prints the medians (µs) and the issue's bound: Python <= 2 x native + 5 µs.
"""

import json
import statistics
import subprocess
import sys
import time

import fulcrum


def python_tick_us(scene, ticks):
    """The median time of `ctl.tick(q)` over `ticks` ticks of the scene's dense controller,
    µs (the state integrated outside the timing, as the ideal backend does)."""
    ctl = scene.controller(solver="dense")
    q = ctl.start.copy()
    times = []
    for _ in range(ticks):
        t0 = time.perf_counter_ns()
        qdot = ctl.tick(q)
        times.append((time.perf_counter_ns() - t0) / 1e3)
        q = q + qdot * ctl.dt
    return statistics.median(times)


def native_tick_us(binary, scene_file, ticks):
    out = subprocess.run(
        [binary, "bench", scene_file, "--ticks", str(ticks), "--json"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)["solvers"]["dense"]["tick_us"]["median"]


def main():
    binary, scene_file = sys.argv[1], sys.argv[2]
    ticks = int(sys.argv[3]) if len(sys.argv) > 3 else 3000
    scene = fulcrum.load(scene_file)
    py, native = [], []
    for _ in range(5):
        native.append(native_tick_us(binary, scene_file, ticks))
        py.append(python_tick_us(scene, ticks))
    p, n = statistics.median(py), statistics.median(native)
    print(f"scene {scene.name}: {ticks} ticks x 5 rounds, medians of the per-round medians")
    print(f"  native tick  {n:.2f} us   (rounds: {', '.join(f'{x:.2f}' for x in native)})")
    print(f"  Python tick  {p:.2f} us   (rounds: {', '.join(f'{x:.2f}' for x in py)})")
    print(f"  bound 2 x native + 5 us = {2 * n + 5:.2f} us: {'met' if p <= 2 * n + 5 else 'NOT met'}")


if __name__ == "__main__":
    main()
