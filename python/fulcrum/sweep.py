"""Parameter sweeps: one run per point of a grid of task parameters, each through the same
lifecycle as ``fulcrum run``, in local processes or as Ray tasks, returned as one table."""

import itertools
import os

#: The summary fields a sweep's table keeps of each run (absent ones are None).
FIELDS = (
    "ended",
    "ticks_run",
    "max_drift_m",
    "rotation_deg",
    "commanded_max_drift_m",
)


def _points(grid):
    names = list(grid)
    for values in itertools.product(*(list(grid[n]) for n in names)):
        yield dict(zip(names, values))


def _run_one(job):
    """One run of a sweep (a top-level function: a process pool or Ray ships it)."""
    import fulcrum

    index, path, text, point, duration, out = job
    scene = fulcrum.Scene(fulcrum._fulcrum.parse(path, text))
    variant = scene.with_parameters(point)
    run = variant.run(duration=duration, out=os.path.join(out, f"run_{index:05d}"))
    s = run.summary
    row = {"run": index, **{k: str(v) for k, v in point.items()}}
    for f in FIELDS:
        row[f] = s.get(f)
    row["solved"] = s.get("status_counts", {}).get("solved", 0)
    row["exit_code"] = run.exit_code
    row["out"] = run.out
    return row


def _executor_process(jobs, workers):
    import concurrent.futures
    import multiprocessing

    # spawn, not fork: the parent may hold threads (a run's loops, Ray's) that a fork
    # would copy half-way.
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        return list(pool.map(_run_one, jobs))


def _executor_ray(jobs, workers):
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False)
    remote = ray.remote(_run_one)
    return ray.get([remote.remote(j) for j in jobs])


def sweep(scene, grid, out, duration=None, executor="process", workers=None):
    """Runs ``scene`` (a path or a ``fulcrum.Scene``) once per point of ``grid``
    (``{"suture.epsilon": ["1e-4 mm", "2e-4 mm"], "suture.omega": [...]}``, values as for
    ``Controller.set``), each run in its own folder ``out/run_NNNNN``. ``executor`` is
    ``"process"`` (local processes, ``workers`` at a time) or ``"ray"`` (each run a Ray
    task: an initialised Ray, a cluster's too, is used as it is; else ``ray.init`` with
    ``workers`` CPUs). Returns one row per run, in grid order: the point, the summary's
    ``FIELDS``, the solved ticks, the exit code and the folder; a pandas DataFrame when
    pandas is installed, else a list of dicts."""
    import fulcrum

    if isinstance(scene, (str, os.PathLike)):
        scene = fulcrum.load(scene)
    os.makedirs(out, exist_ok=True)
    jobs = [
        (i, os.fspath(scene.path), scene.text, point, duration, os.fspath(out))
        for i, point in enumerate(_points(grid))
    ]
    run = {"process": _executor_process, "ray": _executor_ray}.get(executor)
    if run is None:
        raise ValueError(f"executor {executor!r}: expected 'process' or 'ray'")
    rows = sorted(run(jobs, workers), key=lambda r: r["run"])
    try:
        import pandas

        return pandas.DataFrame(rows)
    except ImportError:
        return rows
