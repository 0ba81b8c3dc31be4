//! Tasks written in Python, for prototyping: an object with `shape()` and
//! `update(tick, rows)` (and optionally `start(tick)`) becomes a [`TaskModel`] beside the
//! scene's plugins. Each tick it sees a [`PyTick`] (the state, the time, every frame's
//! pose and Jacobian) and fills a [`PyRows`] of numpy arrays in place; the rows come back
//! through the checks a plugin's do at the ABI: every array its shape, every row value
//! finite (bounds may be ±∞, never NaN), or the tick fails naming the task.

use std::sync::Arc;

use fulcrum_core::{Chain, ModelError, TaskModel, TaskRows, TaskShape, TaskSlot, TickData};
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::matrix;

/// A Python task as registered: its object, name, level and weight.
pub struct Registered {
    pub name: String,
    pub object: Py<PyAny>,
    pub level: usize,
    pub weight: f64,
}

impl Registered {
    /// Another registration of the same object.
    pub fn clone_in(&self, py: Python<'_>) -> Self {
        Registered {
            name: self.name.clone(),
            object: self.object.clone_ref(py),
            level: self.level,
            weight: self.weight,
        }
    }
}

/// The task slots of the registered tasks over `chain` (their shapes asked now).
pub fn slots(py: Python<'_>, tasks: &[Registered], chain: &Chain) -> Result<Vec<TaskSlot>, String> {
    let frames: Arc<Vec<String>> =
        Arc::new(chain.frames().iter().map(|f| f.name.clone()).collect());
    tasks
        .iter()
        .map(|t| {
            let shape =
                shape_of(py, &t.object).map_err(|e| format!("task `{}`: shape(): {e}", t.name))?;
            Ok(TaskSlot {
                name: t.name.clone(),
                level: t.level,
                weight: t.weight,
                model: Box::new(PyTask {
                    name: t.name.clone(),
                    object: t.object.clone_ref(py),
                    shape,
                    frames: Arc::clone(&frames),
                }),
            })
        })
        .collect()
}

/// `shape()`'s dict: `objective_rows`, `inequality_rows`, `bounds`, `outputs` (names).
fn shape_of(py: Python<'_>, object: &Py<PyAny>) -> PyResult<TaskShape> {
    let d = object.call_method0(py, "shape")?;
    let d = d.bind(py).cast::<PyDict>().map_err(|_| {
        PyValueError::new_err("expected a dict: objective_rows, inequality_rows, bounds, outputs")
    })?;
    let get = |k: &str| d.get_item(k).ok().flatten();
    let count = |k: &str| -> PyResult<usize> { get(k).map_or(Ok(0), |v| v.extract()) };
    Ok(TaskShape {
        objective_rows: count("objective_rows")?,
        inequality_rows: count("inequality_rows")?,
        cone_dims: Vec::new(),
        bounds: get("bounds").map_or(Ok(false), |v| v.extract())?,
        outputs: get("outputs").map_or(Ok(Vec::new()), |v| v.extract())?,
    })
}

struct PyTask {
    name: String,
    object: Py<PyAny>,
    shape: TaskShape,
    frames: Arc<Vec<String>>,
}

fn failed(call: &'static str, message: String) -> ModelError {
    ModelError {
        call,
        message,
        panicked: false,
    }
}

impl TaskModel for PyTask {
    fn shape(&self) -> &TaskShape {
        &self.shape
    }

    fn start(&mut self, tick: &TickData) -> Result<(), ModelError> {
        Python::attach(|py| {
            let object = self.object.bind(py);
            if !object.hasattr("start").unwrap_or(false) {
                return Ok(());
            }
            let t = PyTick::of(tick, &self.frames);
            object
                .call_method1("start", (t,))
                .map(drop)
                .map_err(|e| failed("start", format!("Python task `{}`: {e}", self.name)))
        })
    }

    fn update(&mut self, tick: &TickData, rows: &mut TaskRows) -> Result<(), ModelError> {
        Python::attach(|py| {
            let t = PyTick::of(tick, &self.frames);
            let r = Bound::new(py, PyRows::new(py, rows))
                .map_err(|e| failed("update", e.to_string()))?;
            self.object
                .call_method1(py, "update", (t, r.clone()))
                .map_err(|e| failed("update", format!("Python task `{}`: {e}", self.name)))?;
            r.borrow()
                .copy_into(py, rows)
                .map_err(|e| failed("update", format!("Python task `{}`: {e}", self.name)))
        })
    }
}

/// One tick as a Python task sees it: `t`, `dt`, `tick`, `q` and each frame's `pose`
/// (4×4) and `jacobian` (6 × n, [v; ω] in the world frame).
#[pyclass(module = "fulcrum", name = "Tick")]
pub struct PyTick {
    #[pyo3(get)]
    t: f64,
    #[pyo3(get)]
    dt: f64,
    #[pyo3(get)]
    tick: u64,
    q: Vec<f64>,
    poses: Vec<f64>,
    jacobians: Vec<f64>,
    frames: Arc<Vec<String>>,
}

impl PyTick {
    fn of(tick: &TickData, frames: &Arc<Vec<String>>) -> Self {
        PyTick {
            t: tick.t,
            dt: tick.dt,
            tick: tick.tick,
            q: tick.q.clone(),
            poses: tick.poses.clone(),
            jacobians: tick.jacobians.clone(),
            frames: Arc::clone(frames),
        }
    }

    fn index(&self, frame: &str) -> PyResult<usize> {
        self.frames.iter().position(|f| f == frame).ok_or_else(|| {
            PyValueError::new_err(format!(
                "no frame `{frame}`; frames: {}",
                self.frames.join(", ")
            ))
        })
    }
}

#[pymethods]
impl PyTick {
    /// The state (SI).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.q)
    }

    /// The frame names.
    #[getter]
    fn frames(&self) -> Vec<String> {
        self.frames.to_vec()
    }

    /// `T_world_frame`, 4×4.
    fn pose<'py>(&self, py: Python<'py>, frame: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.index(frame)?;
        let m = DMatrix::from_column_slice(4, 4, &self.poses[16 * f..16 * f + 16]);
        Ok(matrix(py, &m))
    }

    /// The frame's world Jacobian, 6 × n, rows [v; ω].
    fn jacobian<'py>(&self, py: Python<'py>, frame: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.index(frame)?;
        let n = self.q.len();
        let m = DMatrix::from_column_slice(6, n, &self.jacobians[6 * n * f..6 * n * (f + 1)]);
        Ok(matrix(py, &m))
    }
}

/// The rows a Python task fills in place: `a` (objective rows × n), `b`, `w` (weights,
/// 1), `g` (inequality rows × n: g·ṡ ≥ h), `h`, `lower`, `upper` (rate bounds, ±∞),
/// `outputs`.
#[pyclass(module = "fulcrum", name = "Rows")]
pub struct PyRows {
    #[pyo3(get)]
    a: Py<PyArray2<f64>>,
    #[pyo3(get)]
    b: Py<PyArray1<f64>>,
    #[pyo3(get)]
    w: Py<PyArray1<f64>>,
    #[pyo3(get)]
    g: Py<PyArray2<f64>>,
    #[pyo3(get)]
    h: Py<PyArray1<f64>>,
    #[pyo3(get)]
    lower: Py<PyArray1<f64>>,
    #[pyo3(get)]
    upper: Py<PyArray1<f64>>,
    #[pyo3(get)]
    outputs: Py<PyArray1<f64>>,
}

impl PyRows {
    fn new(py: Python<'_>, rows: &TaskRows) -> Self {
        let v = |x: &[f64]| PyArray1::from_slice(py, x).unbind();
        PyRows {
            a: matrix(py, &rows.a).unbind(),
            b: v(&rows.b),
            w: v(&rows.w),
            g: matrix(py, &rows.g).unbind(),
            h: v(&rows.h),
            lower: v(&rows.lower),
            upper: v(&rows.upper),
            outputs: v(&rows.outputs),
        }
    }

    /// The arrays back into `rows`, checked: each its shape (a task may not resize
    /// them), every value finite (bounds: not NaN).
    fn copy_into(&self, py: Python<'_>, rows: &mut TaskRows) -> Result<(), String> {
        copy_matrix(py, "a", &self.a, &mut rows.a)?;
        copy_matrix(py, "g", &self.g, &mut rows.g)?;
        for (name, from, to, bound) in [
            ("b", &self.b, &mut rows.b, false),
            ("w", &self.w, &mut rows.w, false),
            ("h", &self.h, &mut rows.h, false),
            ("outputs", &self.outputs, &mut rows.outputs, false),
            ("lower", &self.lower, &mut rows.lower, true),
            ("upper", &self.upper, &mut rows.upper, true),
        ] {
            let arr: PyReadonlyArray1<'_, f64> = from.bind(py).readonly();
            let s = arr.as_slice().map_err(|e| format!("rows.{name}: {e}"))?;
            if s.len() != to.len() {
                return Err(format!(
                    "rows.{name} has {} values; its shape says {}",
                    s.len(),
                    to.len()
                ));
            }
            if let Some(i) = s
                .iter()
                .position(|x| if bound { x.is_nan() } else { !x.is_finite() })
            {
                return Err(format!("rows.{name}[{i}] = {} is not finite", s[i]));
            }
            to.copy_from_slice(s);
        }
        Ok(())
    }
}

fn copy_matrix(
    py: Python<'_>,
    name: &str,
    from: &Py<PyArray2<f64>>,
    to: &mut DMatrix<f64>,
) -> Result<(), String> {
    let arr: PyReadonlyArray2<'_, f64> = from.bind(py).readonly();
    let v = arr.as_array();
    if v.dim() != (to.nrows(), to.ncols()) {
        return Err(format!(
            "rows.{name} is {:?}; its shape says ({}, {})",
            v.dim(),
            to.nrows(),
            to.ncols()
        ));
    }
    for ((i, j), x) in v.indexed_iter() {
        if !x.is_finite() {
            return Err(format!("rows.{name}[{i}, {j}] = {x} is not finite"));
        }
        to[(i, j)] = *x;
    }
    Ok(())
}
