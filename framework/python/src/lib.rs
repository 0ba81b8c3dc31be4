//! The native module of the `fulcrum` Python package (python/): a scene loaded from its
//! TOML file ([`load`]), run whole through the same lifecycle as `fulcrum run`
//! ([`Scene::run`]), or its controller stepped from the caller's own simulator
//! ([`Controller::tick`], numpy in and out, SI), with the QP of each level as solved, the
//! live-change path and the active rows per task. Every refusal is a Python exception
//! naming its cause (`SceneError` with file:line:col, `ValueError` for a refused value or a
//! non-finite state, `FulcrumError` for a plugin that failed): nothing aborts the
//! interpreter (plugins run behind the host's panic barrier). The Python half
//! (python/fulcrum/__init__.py) adds the trajectory as numpy columns and the log reader.

mod task;

use std::path::PathBuf;
use std::sync::atomic::{AtomicI32, Ordering};

use fulcrum_core::{Controller, Motion};
use fulcrum_host::{Registry, Scene as HostScene};
use fulcrum_launch::Overrides;
use fulcrum_lifecycle::{Collected, RunOptions};
use nalgebra::{DMatrix, DVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

create_exception!(
    _fulcrum,
    FulcrumError,
    PyException,
    "A run or a plugin failed."
);
create_exception!(
    _fulcrum,
    SceneError,
    FulcrumError,
    "A scene refused: the message says where (file:line:col) and what would be right."
);

/// Loads and validates a scene file (its plugins are resolved when it is built).
#[pyfunction]
fn load(path: PathBuf) -> PyResult<Scene> {
    let scene = HostScene::load(&path).map_err(|e| SceneError::new_err(e.to_string()))?;
    Ok(Scene {
        path,
        scene,
        tasks: Vec::new(),
        chain: Default::default(),
    })
}

/// A scene from its text, read as if it were the file at `path` (relative paths resolve
/// against its folder): how a sweep ships a scene edited in the parent to a worker.
#[pyfunction]
fn parse(path: PathBuf, text: String) -> PyResult<Scene> {
    let scene = HostScene::parse(&path, text).map_err(|e| SceneError::new_err(e.to_string()))?;
    Ok(Scene {
        path,
        scene,
        tasks: Vec::new(),
        chain: Default::default(),
    })
}

/// A run log (run.mcap) read back as JSON text: `metadata`, `truncated`, `damage` (each
/// damaged region said), `messages` (`[topic, t, message]` in file order). A killed run's
/// log reads up to its last whole record; what is not an MCAP log raises `FulcrumError`.
#[pyfunction]
fn read_log_json(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    let back = py
        .detach(|| fulcrum_log::read(&path))
        .map_err(FulcrumError::new_err)?;
    let messages: Vec<serde_json::Value> = back
        .messages
        .into_iter()
        .map(|m| serde_json::json!([m.topic, m.t, m.value]))
        .collect();
    let v = serde_json::json!({
        "metadata": back.metadata,
        "truncated": back.truncated,
        "damage": back.damage.iter().map(|d| d.to_string()).collect::<Vec<_>>(),
        "messages": messages,
    });
    Ok(v.to_string())
}

/// The folder the plugins of this module's own build are in (the workspace's
/// `target/PROFILE`), added to the plugin search path by the package.
#[pyfunction]
fn build_plugin_dir() -> String {
    // OUT_DIR is target/PROFILE/build/fulcrum-python-HASH/out.
    let out = PathBuf::from(env!("FULCRUM_PYTHON_OUT_DIR"));
    out.ancestors()
        .nth(3)
        .map(|p| p.display().to_string())
        .unwrap_or_default()
}

/// A scene, loaded.
#[pyclass(unsendable, module = "fulcrum")]
struct Scene {
    path: PathBuf,
    scene: HostScene,
    /// Tasks written in Python ([`Scene::add_task`]), after the scene's.
    tasks: Vec<task::Registered>,
    /// The chain's joints and tool frames, from the first build that asked (the scene's
    /// text does not change after loading: building it again would give the same).
    chain: std::cell::OnceCell<(Vec<fulcrum_core::Coord>, Vec<String>)>,
}

/// A built scene's controller and the plugin libraries it runs (dropped after it: fields
/// drop in order).
struct BuiltController {
    controller: Controller,
    start: Vec<f64>,
    dt: f64,
    _registry: Registry,
}

fn build(scene: &HostScene, solver: Option<String>) -> PyResult<BuiltController> {
    build_with(scene, solver, None)
}

/// The scene's controller, checked as a run's is (`fulcrum_launch::check_with`); with
/// Python tasks, those after the scene's.
fn build_with(
    scene: &HostScene,
    solver: Option<String>,
    python_tasks: Option<(Python<'_>, &[task::Registered])>,
) -> PyResult<BuiltController> {
    let mut registry = Registry::new();
    let o = Overrides {
        solver,
        ..Overrides::default()
    };
    let mut extra = |chain: &fulcrum_core::Chain| match python_tasks {
        Some((py, tasks)) => task::slots(py, tasks, chain),
        None => Ok(Vec::new()),
    };
    let built = fulcrum_launch::check_with(scene, &mut registry, &o, &mut extra)
        .map_err(SceneError::new_err)?;
    Ok(BuiltController {
        controller: built.controller,
        start: built.start,
        dt: scene.optimizer.dt,
        _registry: registry,
    })
}

fn unit(m: Motion) -> &'static str {
    match m {
        Motion::Linear => "m",
        Motion::Angular => "rad",
    }
}

/// What stopped a run before its end.
enum Stopped {
    /// Nothing: it ran to its end (or failed).
    No,
    /// A signal Python handles (Ctrl-C's `KeyboardInterrupt`): raised once the run is done.
    Python(PyErr),
    /// A stop signal whose disposition was the default (SIGTERM, SIGHUP, ...): once the
    /// run is done the process ends by it, as it would have without the run.
    Signal(i32),
}

/// Runs `run` on a thread of its own while this one, the interpreter's, watches for
/// signals every 50 ms and sets `stop` on one, so the run ends as a signal ends the
/// CLI's: motion stopped, backend deactivated, folder finished. Ctrl-C reaches the run
/// through Python's own handler (`check_signals`); the other stop signals that have
/// their default disposition get the CLI's handler for the length of the run.
fn run_watching_signals<T: Send>(
    py: Python<'_>,
    run: impl FnOnce() -> T + Send,
    stop: &'static AtomicI32,
) -> PyResult<(T, Stopped)> {
    use fulcrum_lifecycle::signals;
    let saved = signals::install_where_default(&[libc::SIGINT]);
    // A signal an earlier run of this process already answered.
    signals::STOP.store(0, Ordering::SeqCst);
    let ran = std::thread::scope(|s| {
        let handle = s.spawn(run);
        let mut stopped = Stopped::No;
        while !handle.is_finished() {
            py.detach(|| std::thread::sleep(std::time::Duration::from_millis(50)));
            if !matches!(stopped, Stopped::No) {
                continue;
            }
            let sig = signals::STOP.load(Ordering::SeqCst);
            if sig != 0 {
                stop.store(sig, Ordering::SeqCst);
                stopped = Stopped::Signal(sig);
            } else if let Err(e) = py.check_signals() {
                stop.store(libc::SIGINT, Ordering::SeqCst);
                stopped = Stopped::Python(e);
            }
        }
        handle
            .join()
            .map(|r| (r, stopped))
            .map_err(|_| FulcrumError::new_err("the run's thread panicked"))
    });
    signals::restore(saved);
    // A signal that came after the run's last look but before the handlers were put back
    // still ends the process as it would have.
    let late = signals::STOP.swap(0, Ordering::SeqCst);
    ran.map(|(r, stopped)| match stopped {
        Stopped::No if late != 0 => (r, Stopped::Signal(late)),
        s => (r, s),
    })
}

impl Scene {
    /// The chain's joints and tool frames, built once.
    fn chain(&self) -> PyResult<&(Vec<fulcrum_core::Coord>, Vec<String>)> {
        if let Some(c) = self.chain.get() {
            return Ok(c);
        }
        let b = build(&self.scene, None)?;
        let chain = b.controller.chain();
        let tools = chain
            .tools()
            .iter()
            .map(|&i| chain.frames()[i].name.clone())
            .collect();
        Ok(self.chain.get_or_init(|| (chain.joints().to_vec(), tools)))
    }
}

#[pymethods]
impl Scene {
    /// The scene's name.
    #[getter]
    fn name(&self) -> String {
        self.scene.name.clone()
    }

    /// The scene file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// The joints in state order: name, unit, lower, upper, max_speed (SI).
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.chain()?
            .0
            .iter()
            .map(|j| {
                let d = PyDict::new(py);
                d.set_item("name", &j.name)?;
                d.set_item("unit", unit(j.motion))?;
                d.set_item("lower", j.lower)?;
                d.set_item("upper", j.upper)?;
                d.set_item("max_speed", j.max_speed)?;
                Ok(d)
            })
            .collect()
    }

    /// The tool frames, base robot's first.
    #[getter]
    fn tools(&self) -> PyResult<Vec<String>> {
        Ok(self.chain()?.1.clone())
    }

    /// The tasks in scene order: name, plugin, level, weight.
    #[getter]
    fn tasks<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.scene
            .tasks
            .iter()
            .map(|t| {
                let d = PyDict::new(py);
                d.set_item("name", &t.name.0)?;
                d.set_item("plugin", &t.plugin.0)?;
                d.set_item("level", t.level)?;
                d.set_item("weight", t.weight)?;
                Ok(d)
            })
            .collect()
    }

    /// Runs the scene as `fulcrum run` does (the same lifecycle: checks, output folder,
    /// log, summary, plots) with its Python tasks, on a thread of its own while this one
    /// watches for signals ([`run_watching_signals`]). Returns a dict: `out`, `ended`,
    /// `exit_code`, `summary` (JSON text), `report` and `messages` (the lines the CLI
    /// would print on stdout and stderr). A refused scene raises `SceneError`.
    #[pyo3(signature = (duration=None, out=None, plots=false, solver=None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        duration: Option<f64>,
        out: Option<PathBuf>,
        plots: bool,
        solver: Option<String>,
    ) -> PyResult<Bound<'py, PyDict>> {
        // The stop flag of this run alone: the loops read it through a `&'static`
        // (the CLI's is its signal handlers' static); 4 bytes a run are the price.
        let stop: &'static AtomicI32 = Box::leak(Box::new(AtomicI32::new(0)));
        let opts = RunOptions {
            text: Some(self.scene.source.text.clone()),
            out,
            duration,
            no_plots: !plots,
            solver,
            stop,
            ..RunOptions::new(self.path.clone())
        };
        let tasks: Vec<task::Registered> = self.tasks.iter().map(|t| t.clone_in(py)).collect();
        let run = move || {
            let mut term = Collected::default();
            // Python's tasks take the interpreter's lock when the optimizer calls them.
            let mut extra =
                |chain: &fulcrum_core::Chain| Python::attach(|py| task::slots(py, &tasks, chain));
            let r = fulcrum_lifecycle::run_with_tasks(&opts, None, &mut term, &mut extra);
            (r, term)
        };
        let ((result, lines), stopped) = run_watching_signals(py, run, stop)?;
        let outcome = result.map_err(SceneError::new_err)?;
        let d = PyDict::new(py);
        d.set_item("out", outcome.out.display().to_string())?;
        d.set_item("ended", outcome.ended.name())?;
        d.set_item("exit_code", fulcrum_lifecycle::exit_code(&outcome))?;
        d.set_item("summary", outcome.summary.to_string())?;
        d.set_item("report", lines.out)?;
        d.set_item("messages", lines.err)?;
        match stopped {
            Stopped::No => Ok(d),
            Stopped::Python(e) => Err(pyo3::exceptions::PyKeyboardInterrupt::new_err(format!(
                "the run was stopped ({e}) and its folder finished: {}",
                outcome.out.display()
            ))),
            Stopped::Signal(sig) => {
                // SAFETY: raise has no preconditions; `sig`'s default disposition is back.
                unsafe { libc::raise(sig) };
                Ok(d)
            }
        }
    }

    /// This scene with task parameters set (`{"suture.epsilon": "2e-4 mm", ...}`, values
    /// as for `Controller.set`) and robot parameters (`"robot.slu.length": "45.5 mm"`): a
    /// new scene whose text is the edited scene's, validated as a file would be
    /// (`SceneError` if refused). The file is not written.
    fn with_parameters(&self, values: &Bound<'_, PyDict>) -> PyResult<Scene> {
        let mut scene = self.scene.clone();
        for (k, v) in values.iter() {
            let name: String = k.extract()?;
            let value = toml_value(&v)?;
            // `robot.NAME.PARAMETER` is a robot's (a task's parameters have no dot).
            let edited = match name.strip_prefix("robot.").and_then(|r| r.split_once('.')) {
                Some((robot, parameter)) => scene.with_robot_parameter(robot, parameter, &value),
                None => {
                    let (task, parameter) = task_parameter(&name)?;
                    scene.with_parameter(task, parameter, &value)
                }
            };
            scene = edited.map_err(SceneError::new_err)?;
        }
        Ok(Python::attach(|py| Scene {
            path: self.path.clone(),
            scene,
            tasks: self.tasks.iter().map(|t| t.clone_in(py)).collect(),
            chain: Default::default(),
        }))
    }

    /// Adds a task written in Python, after the scene's: an object with `shape()` (a
    /// dict: `objective_rows`, `inequality_rows`, `bounds`, `outputs`) and
    /// `update(tick, rows)` (fills the numpy arrays of `rows` in place; `tick` has `q`,
    /// `t`, `pose(frame)`, `jacobian(frame)`), optionally `start(tick)`. Its rows go
    /// through the checks a plugin's do (shapes, finite values), in `controller()` and in
    /// `run()` alike.
    #[pyo3(signature = (name, task, level=0, weight=1.0))]
    fn add_task(
        &mut self,
        name: String,
        task: Py<PyAny>,
        level: usize,
        weight: f64,
    ) -> PyResult<()> {
        if self.scene.tasks.iter().any(|t| t.name.0 == name)
            || self.tasks.iter().any(|t| t.name == name)
        {
            return Err(PyValueError::new_err(format!(
                "task `{name}`: the scene has a task of that name"
            )));
        }
        if !(weight.is_finite() && weight > 0.0) {
            return Err(PyValueError::new_err(format!(
                "task `{name}`: weight {weight} must be a positive number"
            )));
        }
        self.tasks.push(task::Registered {
            name,
            object: task,
            level,
            weight,
        });
        Ok(())
    }

    /// The scene's text as loaded (or as edited by `with_parameters`).
    #[getter]
    fn text(&self) -> String {
        self.scene.source.text.clone()
    }

    /// The scene's controller at its start state, to step from the caller's simulator.
    #[pyo3(signature = (solver=None))]
    fn controller(&self, py: Python<'_>, solver: Option<String>) -> PyResult<PyController> {
        let mut b = build_with(&self.scene, solver, Some((py, &self.tasks)))?;
        b.controller
            .start(&b.start)
            .map_err(|e| FulcrumError::new_err(e.to_string()))?;
        let n = b.start.len();
        Ok(PyController {
            b,
            sdot: DVector::zeros(n),
            ticks: 0,
            status: "not ticked".into(),
            detail: String::new(),
            active_rows: 0,
            max_violation: f64::NAN,
            conflicting: Vec::new(),
            lower_level_failure: None,
        })
    }

    /// The scene's chain for forward kinematics: `pose(q, frame)`, `jacobian(q, frame)`.
    fn kinematics(&self) -> PyResult<PyKinematics> {
        let mut b = build(&self.scene, None)?;
        b.controller.chain_mut().ask_all_frames();
        Ok(PyKinematics { b, at: None })
    }
}

/// The scene's chain for forward kinematics from Python (a build of its own, every
/// frame evaluated: a caller's simulator, or the truth a study compares the controller's
/// belief with).
#[pyclass(unsendable, name = "Kinematics", module = "fulcrum")]
struct PyKinematics {
    b: BuiltController,
    /// The state the chain was last evaluated at.
    at: Option<Vec<f64>>,
}

impl PyKinematics {
    /// The chain evaluated at `q` (checked as `Controller.tick` checks it) and frame
    /// `frame`'s index.
    fn at(&mut self, q: &[f64], frame: &str) -> PyResult<usize> {
        let chain = self.b.controller.chain_mut();
        let f = chain.frame_index(frame).ok_or_else(|| {
            let names: Vec<&str> = chain.frames().iter().map(|f| f.name.as_str()).collect();
            PyValueError::new_err(format!("no frame `{frame}`; frames: {}", names.join(", ")))
        })?;
        check_state(chain.joints(), q)?;
        if self.at.as_deref() != Some(q) {
            chain
                .evaluate(q)
                .map_err(|e| FulcrumError::new_err(e.to_string()))?;
            self.at = Some(q.to_vec());
        }
        Ok(f)
    }
}

#[pymethods]
impl PyKinematics {
    /// Every frame's name (the world, each robot's base, published links and tool).
    #[getter]
    fn frames(&self) -> Vec<String> {
        let chain = self.b.controller.chain();
        chain.frames().iter().map(|f| f.name.clone()).collect()
    }

    /// The joint names in state order.
    #[getter]
    fn joints(&self) -> Vec<String> {
        let chain = self.b.controller.chain();
        chain.joints().iter().map(|j| j.name.clone()).collect()
    }

    /// `T_world_frame` at state `q` (numpy, n, SI): a 4×4 homogeneous transform, metres.
    fn pose<'py>(
        &mut self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.at(q.as_slice()?, frame)?;
        let t = self.b.controller.chain().pose(f).to_homogeneous();
        Ok(matrix(py, &DMatrix::from_column_slice(4, 4, t.as_slice())))
    }

    /// The frame's world Jacobian at `q`: 6 × n, rows [v; ω] (m/s and rad/s per unit
    /// joint rate), v of the frame's origin.
    fn jacobian<'py>(
        &mut self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
        frame: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.at(q.as_slice()?, frame)?;
        Ok(matrix(py, self.b.controller.chain().jacobian(f)))
    }
}

/// A state of the chain's length with every value finite, or a `ValueError` naming the
/// joint.
fn check_state(joints: &[fulcrum_core::Coord], q: &[f64]) -> PyResult<()> {
    if q.len() != joints.len() {
        return Err(PyValueError::new_err(format!(
            "the state has {} values; the scene's chain has {} joints ({})",
            q.len(),
            joints.len(),
            joints
                .iter()
                .map(|j| j.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    match joints.iter().zip(q).find(|(_, v)| !v.is_finite()) {
        Some((j, v)) => Err(PyValueError::new_err(format!(
            "joint `{}`: the state's value {v} is not finite",
            j.name
        ))),
        None => Ok(()),
    }
}

/// A controller stepped by the caller: `tick(q)` at t = k·dt for its k-th call.
#[pyclass(unsendable, name = "Controller", module = "fulcrum")]
struct PyController {
    b: BuiltController,
    sdot: DVector<f64>,
    ticks: u64,
    status: String,
    detail: String,
    active_rows: usize,
    max_violation: f64,
    /// The last tick's conflicting tasks (an infeasible level's minimal set).
    conflicting: Vec<String>,
    /// The last tick's failed lower level, if it was solved past one (level, words).
    lower_level_failure: Option<(usize, String)>,
}

/// `task.parameter` split at its first dot.
fn task_parameter(name: &str) -> PyResult<(&str, &str)> {
    name.split_once('.').ok_or_else(|| {
        PyValueError::new_err(format!(
            "`{name}`: expected TASK.PARAMETER, e.g. suture.epsilon"
        ))
    })
}

/// A matrix as a numpy array (row-major, as numpy's default).
pub(crate) fn matrix<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn vector<'py>(py: Python<'py>, v: &DVector<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

#[pymethods]
impl PyController {
    /// One optimizer tick at state `q` (numpy, n, SI, state order): returns ṡ (n, m/s and
    /// rad/s), zero when the solve did not succeed (then `status` says why). A state of
    /// the wrong length or with a non-finite value raises `ValueError` naming the joint.
    fn tick<'py>(
        &mut self,
        py: Python<'py>,
        q: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = q.as_slice()?;
        check_state(self.b.controller.chain().joints(), q)?;
        let t = self.ticks as f64 * self.b.dt;
        let outcome = self
            .b
            .controller
            .tick(q, t, self.ticks, &mut self.sdot)
            .map_err(|e| FulcrumError::new_err(e.to_string()))?;
        self.ticks += 1;
        self.status = format!("{:?}", outcome.status);
        self.detail = outcome.detail;
        self.active_rows = outcome.active_rows;
        self.max_violation = outcome.max_violation;
        self.conflicting = outcome.conflicting_tasks;
        self.lower_level_failure = outcome.lower_level_failure;
        Ok(vector(py, &self.sdot))
    }

    /// The last tick's solve status (`Solved`, `Infeasible`, ...).
    #[getter]
    fn status(&self) -> String {
        self.status.clone()
    }

    /// The optimizer period, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.b.dt
    }

    /// The scene's start state (SI).
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.b.start)
    }

    /// Ticks run.
    #[getter]
    fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The joint names in state order.
    #[getter]
    fn joints(&self) -> Vec<String> {
        let joints = self.b.controller.chain().joints();
        joints.iter().map(|j| j.name.clone()).collect()
    }

    /// The QP of priority level `level` as last solved, as numpy arrays:
    /// min ½xᵀPx + qᵀx (and its least-squares form A, b when it has one) subject to
    /// G x ≥ h, lb ≤ x ≤ ub, and the cones C x + d (dims `cone_dims`); the last
    /// 2·`held_pairs` rows of G hold the levels above.
    #[pyo3(signature = (level=0))]
    fn qp<'py>(&self, py: Python<'py>, level: usize) -> PyResult<Bound<'py, PyDict>> {
        let qps = self.b.controller.level_qps();
        let qp = qps.get(level).ok_or_else(|| {
            PyValueError::new_err(format!(
                "level {level}: the scene has {} level(s), 0 to {}",
                qps.len(),
                qps.len().saturating_sub(1)
            ))
        })?;
        let d = PyDict::new(py);
        d.set_item("P", matrix(py, &qp.p))?;
        d.set_item("q", vector(py, &qp.q))?;
        if let Some((a, b)) = &qp.ls {
            d.set_item("A", matrix(py, a))?;
            d.set_item("b", vector(py, b))?;
        }
        d.set_item("G", matrix(py, &qp.g))?;
        d.set_item("h", vector(py, &qp.h))?;
        d.set_item("lb", vector(py, &qp.lb))?;
        d.set_item("ub", vector(py, &qp.ub))?;
        d.set_item("C", matrix(py, &qp.c))?;
        d.set_item("d", vector(py, &qp.d))?;
        d.set_item("cone_dims", qp.cone_dims.clone())?;
        d.set_item("held_pairs", qp.held_pairs)?;
        Ok(d)
    }

    /// A live parameter change, `task.parameter`, with its value as a scene writes it
    /// (`"2e-4 mm"`, `0.5`, `[1, 2]`; a string that is not a TOML value is the string, as
    /// at the keyboard's prompt): validated and applied whole before the next tick, or
    /// refused with the reason (`ValueError`) and nothing changed. Returns the value as
    /// applied (SI).
    fn set(&mut self, name: &str, value: &Bound<'_, PyAny>) -> PyResult<String> {
        let value = toml_value(value)?;
        let value = value.as_str();
        let (task, parameter) = task_parameter(name)?;
        self.b
            .controller
            .set_parameter(task, parameter, value)
            .map_err(PyValueError::new_err)
    }

    /// What the last tick did: status and the solver's words, the rows active at the
    /// answer in all and per task, the rows per task, the largest scaled violation, and
    /// when a level was infeasible the tasks that conflict (a minimal set: no proper
    /// subset of them conflicts; `level K optimum` stands for a higher level's held
    /// optimum), else an empty list; `lower_level_failure`: `(level, words)` when a level
    /// below the first failed and the tick sent the answer of the level above, else `None`.
    fn explain<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = &self.b.controller;
        let d = PyDict::new(py);
        d.set_item("status", &self.status)?;
        d.set_item("detail", &self.detail)?;
        d.set_item("active_rows", self.active_rows)?;
        d.set_item("max_violation", self.max_violation)?;
        let per_task = PyDict::new(py);
        let rows = PyDict::new(py);
        for (i, t) in c.tasks().iter().enumerate() {
            per_task.set_item(&t.name, c.task_active().get(i).copied().unwrap_or(0))?;
            let r = &c.task_rows()[i];
            rows.set_item(&t.name, format!("{r:?}"))?;
        }
        d.set_item("active_per_task", per_task)?;
        d.set_item("rows_per_task", rows)?;
        d.set_item("conflicting_tasks", self.conflicting.clone())?;
        d.set_item("lower_level_failure", self.lower_level_failure.clone())?;
        let levels = pyo3::types::PyList::empty(py);
        for l in c.level_report(&self.sdot) {
            let e = PyDict::new(py);
            e.set_item("level", l.level)?;
            e.set_item("tasks", l.tasks)?;
            e.set_item("residual", l.residual)?;
            e.set_item("solved", l.solved)?;
            e.set_item("blocked_by", l.blocked_by)?;
            levels.append(e)?;
        }
        d.set_item("levels", levels)?;
        Ok(d)
    }
}

/// A Python value as the TOML text of a parameter: a number or a bool as TOML writes it,
/// a string as it is when it is a TOML value already (a number, a bool, an array, a quoted
/// string), else quoted (`2e-4 mm` is the string "2e-4 mm").
fn toml_value(v: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(b) = v.extract::<bool>() {
        return Ok(b.to_string());
    }
    if let Ok(i) = v.extract::<i64>() {
        return Ok(i.to_string());
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(format!("{x:?}"));
    }
    let s: String = v.extract().map_err(|_| {
        PyValueError::new_err(
            "a parameter's value is a number, a bool or a string as a scene writes it",
        )
    })?;
    let t = s.trim();
    let literal = t.parse::<f64>().is_ok()
        || matches!(t, "true" | "false")
        || t.starts_with(['"', '\'', '[', '{']);
    Ok(if literal {
        t.to_string()
    } else {
        format!("{:?}", t)
    })
}

#[pymodule]
fn _fulcrum(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(parse, m)?)?;
    m.add_function(wrap_pyfunction!(build_plugin_dir, m)?)?;
    m.add_function(wrap_pyfunction!(read_log_json, m)?)?;
    m.add_class::<Scene>()?;
    m.add_class::<PyController>()?;
    m.add_class::<PyKinematics>()?;
    m.add_class::<task::PyTick>()?;
    m.add_class::<task::PyRows>()?;
    m.add("FulcrumError", m.py().get_type::<FulcrumError>())?;
    m.add("SceneError", m.py().get_type::<SceneError>())?;
    Ok(())
}
