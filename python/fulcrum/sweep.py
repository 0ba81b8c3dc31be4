"""Parameter sweeps: one run per point of a grid (and per seed), each through the same
lifecycle as ``fulcrum run`` or through a study function of the caller's, in local
processes or as Ray tasks, returned as one table."""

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


def _split(point):
    """A grid point's scene parameters (``task.parameter``) and study arguments (no dot)."""
    scene = {k: v for k, v in point.items() if "." in k}
    study = {k: v for k, v in point.items() if "." not in k}
    return scene, study


def _run_one(job):
    """One run of a sweep (a top-level function: a process pool or Ray ships it)."""
    import fulcrum

    index, path, text, point, seed, duration, out, study = job
    scene = fulcrum.Scene(fulcrum._fulcrum.parse(path, text))
    parameters, arguments = _split(point)
    variant = scene.with_parameters(parameters)
    folder = os.path.join(out, f"run_{index:05d}")
    row = {"run": index, **{k: (str(v) if "." in k else v) for k, v in point.items()}}
    if seed is not None:
        row["seed"] = seed
    if study is not None:
        os.makedirs(folder, exist_ok=True)
        row.update(study(variant, seed=seed, out=folder, duration=duration, **arguments))
        return row
    run = variant.run(duration=duration, out=folder)
    s = run.summary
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
        # Runs of a few milliseconds each: shipped in batches, not one message a run.
        chunk = max(1, len(jobs) // (4 * (workers or os.cpu_count() or 1)))
        return list(pool.map(_run_one, jobs, chunksize=chunk))


def _executor_ray(jobs, workers):
    import sys

    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False)
    # A study defined in a script or an example file is shipped whole: a Ray worker
    # (on another machine too) cannot import a module from the caller's folder.
    study = jobs[0][-1] if jobs else None
    module = sys.modules.get(getattr(study, "__module__", None) or "")
    where = getattr(module, "__file__", None) or ""
    if module is not None and "site-packages" not in where and module.__name__ != "__main__":
        ray.cloudpickle.register_pickle_by_value(module)
    remote = ray.remote(_run_one)
    return ray.get([remote.remote(j) for j in jobs])


def _seeds(seeds):
    if seeds is None:
        return [None]
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"seeds={seeds}: expected a count >= 1 or a list of ints")
        return list(range(seeds))
    out = list(seeds)
    if not out or not all(isinstance(s, int) and not isinstance(s, bool) for s in out):
        raise ValueError("seeds: expected a count or a non-empty list of ints")
    return out


def sweep(
    scene,
    grid,
    out,
    duration=None,
    executor="process",
    workers=None,
    seeds=None,
    study=None,
):
    """Runs ``scene`` (a path or a ``fulcrum.Scene``) once per point of ``grid`` and per
    seed, each run in its own folder ``out/run_NNNNN``, and returns one row per run in
    grid order (seeds innermost).

    ``grid`` maps names to lists of values. A name ``task.parameter``
    (``"suture.epsilon": ["1e-4 mm", "2e-4 mm"]``, values as for ``Controller.set``) sets
    the scene's parameter; a name without a dot is an argument of ``study``.

    Without ``study`` each run is ``scene.run`` (the CLI's run); the row has the point,
    the summary's ``FIELDS``, the solved ticks, the exit code and the folder. With
    ``study`` each run is ``study(scene, seed=..., out=folder, duration=..., **arguments)``
    on the variant scene, returning a dict that becomes the row (after the point and the
    seed): a Monte Carlo study steps the controller from its own simulator with noise
    drawn from the seed (examples/python/suture_monte_carlo.py). ``seeds`` is a count
    (0 to n-1) or a list of ints; the scene's own runs are deterministic, so seeds need a
    study.

    ``executor`` is ``"process"`` (local processes, ``workers`` at a time) or ``"ray"``
    (each run a Ray task: an initialised Ray, a cluster's too, is used as it is; else
    ``ray.init`` with ``workers`` CPUs). A study function must be importable by the
    workers (defined at the top level of a module or of a script run as ``__main__``).
    Returns a pandas DataFrame when pandas is installed, else a list of dicts."""
    import fulcrum

    if executor not in ("process", "ray"):
        raise ValueError(f"executor {executor!r}: expected 'process' or 'ray'")
    if isinstance(scene, (str, os.PathLike)):
        scene = fulcrum.load(scene)
    seed_list = _seeds(seeds)
    if seeds is not None and study is None:
        raise ValueError(
            "seeds: a scene's own runs are deterministic (the same scene, the same run); "
            "pass a study function that draws its noise from the seed"
        )
    arguments = [k for k in grid if "." not in k]
    if arguments and study is None:
        raise ValueError(
            f"grid names {arguments}: a scene parameter is TASK.PARAMETER; a name "
            "without a dot is an argument of a study function, and there is none"
        )
    os.makedirs(out, exist_ok=True)
    jobs = [
        (i, os.fspath(scene.path), scene.text, point, seed, duration, os.fspath(out), study)
        for i, (point, seed) in enumerate(
            (p, s) for p in _points(grid) for s in seed_list
        )
    ]
    run = {"process": _executor_process, "ray": _executor_ray}[executor]
    rows = sorted(run(jobs, workers), key=lambda r: r["run"])
    try:
        import pandas

        return pandas.DataFrame(rows)
    except ImportError:
        return rows
