//! A run's figures, made one way whichever path brings the ticks: the telemetry records
//! of a running run ([`crate::Reporter`], for summary.json) or the messages of its log
//! (`fulcrum report`, for report.json). Both hand each tick to [`Figures::observe`] as
//! [`TickValues`], and both write the figures with [`common_fields`]: one function, one
//! set of fields, so that the two files say the same of the same run.

use fulcrum_core::Motion;
use fulcrum_runtime::{Decimated, Histogram};
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Map, Value};

use crate::{twist_angle, PLOT_POINTS};

/// What summary.json and report.json say of the units.
pub const UNITS: &str = "SI: m, rad, s; the suture figures (max_drift_m, rotation_*) are \
                         about the suture task's frame: its origin's displacement from its \
                         start point in the world frame, its rotation about its start z \
                         axis (null in a scene without a suture task); task_outputs are each \
                         output's smallest and largest value over the run, in its task's SI \
                         unit";

/// `max_drift_m_source` of a run with a backend other than the ideal one.
pub const SOURCE_MEASURED: &str =
    "encoder readings and forward kinematics, sampled at the optimizer ticks";

/// `max_drift_m_source` over the ideal backend.
pub const SOURCE_COMMANDED: &str = "the commanded joints (ideal backend: measured = commanded)";

fn matrix(r: &[f64; 9]) -> Matrix3<f64> {
    Matrix3::new(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8])
}

/// The rotation of the gripper about its start z axis, unwrapped over the run.
struct Rotation {
    r0: Matrix3<f64>,
    axis0: Vector3<f64>,
    prev: f64,
    angle: f64,
}

impl Rotation {
    fn new(r0: Matrix3<f64>) -> Self {
        Rotation {
            r0,
            axis0: r0.column(2).into_owned(),
            prev: 0.0,
            angle: 0.0,
        }
    }
    fn add(&mut self, r: &Matrix3<f64>) {
        // A pose the robot could not evaluate (NaN) adds nothing; `from_matrix` in
        // `twist_angle` iterates until it converges, which NaN never does.
        if !r.iter().all(|x| x.is_finite()) {
            return;
        }
        let tw = twist_angle(&(r * self.r0.transpose()), &self.axis0);
        let mut d = tw - self.prev;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        self.angle += d;
        self.prev = tw;
    }
}

/// The suture frame's values at one tick (a scene with a suture task).
#[derive(Clone, Copy, Debug)]
pub struct SutureTick {
    /// The frame origin's drift from its start point by the commanded joints, world, m.
    pub drift_cmd: [f64; 3],
    /// The same by the measured joints (a run with a backend other than the ideal one).
    pub drift_meas: Option<[f64; 3]>,
    /// The frame's orientation by the commanded joints, row-major.
    pub rotation_cmd: [f64; 9],
    /// The same by the measured joints (as `drift_meas`).
    pub rotation_meas: Option<[f64; 9]>,
}

/// One tick (or the run's final record) as the figures take it.
#[derive(Clone, Copy, Debug)]
pub struct TickValues<'a> {
    /// Time, s.
    pub t: f64,
    /// The setpoint (SI).
    pub setpoint: &'a [f64],
    /// The suture frame's values (`None` in a scene without a suture task).
    pub suture: Option<SutureTick>,
    /// The task outputs, in the run's order.
    pub outputs: &'a [f64],
    /// The solve status (`solved`, ..., `fault`, `final`).
    pub status: &'a str,
    /// The operating state (ENABLED, DISABLED, FAULT).
    pub state: &'a str,
    /// Solver time, µs.
    pub solve_us: f64,
}

/// The run's figures, in fixed memory whatever its length.
pub struct Figures {
    /// Whether the plot series are kept.
    plots: bool,
    /// Whether the scene has a suture task (the drift and rotation figures are its).
    pub suture: bool,
    /// Largest |drift| of the suture frame from the measured state, m (0 over the ideal
    /// backend, and without a suture task).
    pub max_drift_measured: f64,
    /// Largest |drift| of the suture frame from the commanded state, m.
    pub max_drift_commanded: f64,
    /// Per task output, its smallest value over the run (+∞: none finite yet).
    pub output_lo: Vec<f64>,
    /// Per task output, its largest value.
    pub output_hi: Vec<f64>,
    /// Per joint, the lowest and highest setpoint (the excursion, exactly).
    pub lo: Vec<f64>,
    /// Highest setpoints.
    pub hi: Vec<f64>,
    rot_cmd: Option<Rotation>,
    rot_meas: Option<Rotation>,
    /// Decimated series for the plots: the setpoints, then (with a suture task) the
    /// suture frame's drift (measured, or commanded over the ideal backend), then the task
    /// outputs ([`Figures::joint_series`], [`Figures::drift_series`],
    /// [`Figures::output_series`]).
    pub series: Decimated,
    /// Solve times of the ticks solved or held (µs).
    pub solve: Histogram,
    /// The last record's setpoint (the run's final state when it completed).
    pub last_setpoint: Vec<f64>,
    /// Records seen.
    pub records: u64,
    /// The first live parameter changes (at most [`crate::MAX_SUMMARY_CHANGES`]).
    pub changes: Vec<Value>,
    /// The operating state of the last tick (not of the final record, which is after the
    /// stop).
    pub last_state: Option<String>,
    /// Whether the run faulted: a record in FAULT, or a fault logged at its end (the run's
    /// fault, or drives not confirmed off).
    pub faulted: bool,
    row: Vec<f64>,
}

impl Figures {
    /// Empty figures of a run of `n` joints and `outputs` task outputs, with or without a
    /// suture task; `plots`: keep the decimated series the plots draw (a run without plots
    /// keeps none: `series` stays empty, and so does the memory it would take, up to 160 KB
    /// per series).
    pub fn new(n: usize, outputs: usize, suture: bool, plots: bool) -> Self {
        let width = n + if suture { 3 } else { 0 } + outputs;
        Figures {
            plots,
            suture,
            max_drift_measured: 0.0,
            max_drift_commanded: 0.0,
            output_lo: vec![f64::INFINITY; outputs],
            output_hi: vec![f64::NEG_INFINITY; outputs],
            lo: vec![f64::INFINITY; n],
            hi: vec![f64::NEG_INFINITY; n],
            rot_cmd: None,
            rot_meas: None,
            series: if plots {
                Decimated::new(width, PLOT_POINTS)
            } else {
                Decimated::new(0, 2)
            },
            solve: Histogram::new(),
            last_setpoint: Vec::with_capacity(n),
            records: 0,
            changes: Vec::new(),
            last_state: None,
            faulted: false,
            row: Vec::with_capacity(width),
        }
    }

    /// Takes one record. The rotations are measured from the first finite orientation:
    /// the measured one over a backend (both rotations then start from where the robot
    /// is), the commanded one over the ideal backend.
    pub fn observe(&mut self, k: &TickValues<'_>) {
        let n = self.lo.len();
        self.records += 1;
        self.row.clear();
        self.row.extend_from_slice(k.setpoint);
        self.row.resize(n, f64::NAN);
        if let (true, Some(s)) = (self.suture, &k.suture) {
            let dc = Vector3::from(s.drift_cmd);
            self.max_drift_commanded = self.max_drift_commanded.max(dc.norm());
            let dm = s.drift_meas.map(Vector3::from);
            if let Some(d) = dm {
                self.max_drift_measured = self.max_drift_measured.max(d.norm());
            }
            let rc = matrix(&s.rotation_cmd);
            let first = match &s.rotation_meas {
                Some(r) => matrix(r),
                None => rc,
            };
            if first.iter().all(|x| x.is_finite()) {
                if s.rotation_meas.is_some() {
                    self.rot_meas.get_or_insert_with(|| Rotation::new(first));
                }
                self.rot_cmd.get_or_insert_with(|| Rotation::new(first));
            }
            if let Some(x) = self.rot_cmd.as_mut() {
                x.add(&rc);
            }
            if let (Some(x), Some(r)) = (self.rot_meas.as_mut(), &s.rotation_meas) {
                x.add(&matrix(r));
            }
            self.row.extend_from_slice(dm.unwrap_or(dc).as_slice());
        } else if self.suture {
            self.row.extend_from_slice(&[f64::NAN; 3]);
        }
        for (i, v) in k.outputs.iter().take(self.output_lo.len()).enumerate() {
            if v.is_finite() {
                self.output_lo[i] = self.output_lo[i].min(*v);
                self.output_hi[i] = self.output_hi[i].max(*v);
            }
        }
        let width = n + if self.suture { 3 } else { 0 } + self.output_lo.len();
        self.row.extend_from_slice(k.outputs);
        self.row.resize(width, f64::NAN);
        for j in 0..n.min(k.setpoint.len()) {
            self.lo[j] = self.lo[j].min(k.setpoint[j]);
            self.hi[j] = self.hi[j].max(k.setpoint[j]);
        }
        self.last_setpoint.clear();
        self.last_setpoint.extend_from_slice(k.setpoint);
        if self.plots {
            self.series.push(k.t, &self.row);
        }
        if k.status != "final" && k.status != "fault" {
            self.solve.add(k.solve_us);
        }
        if k.status != "final" {
            if self.last_state.as_deref() != Some(k.state) {
                self.last_state = Some(k.state.to_string());
            }
            self.faulted |= k.state == "FAULT";
        }
    }

    /// The plot series of the joints (one per joint; none without plots).
    pub fn joint_series(&self) -> &[Vec<f64>] {
        let v = &self.series.values;
        &v[..self.lo.len().min(v.len())]
    }
    /// The plot series of the suture frame's drift (x, y, z), with a suture task.
    pub fn drift_series(&self) -> Option<&[Vec<f64>]> {
        let n = self.lo.len();
        let v = &self.series.values;
        (self.suture && v.len() >= n + 3).then(|| &v[n..n + 3])
    }
    /// The plot series of the task outputs (one per output).
    pub fn output_series(&self) -> &[Vec<f64>] {
        let from = self.lo.len() + if self.suture { 3 } else { 0 };
        let v = &self.series.values;
        &v[from.min(v.len())..]
    }

    /// Rotation of the suture frame about its start z axis from the commanded state, rad.
    pub fn rotation_commanded(&self) -> f64 {
        self.rot_cmd.as_ref().map_or(0.0, |r| r.angle)
    }
    /// The same from the measured state, rad.
    pub fn rotation_measured(&self) -> f64 {
        self.rot_meas.as_ref().map_or(0.0, |r| r.angle)
    }
    /// The run's operating state: FAULT if it faulted, else that of its last tick
    /// (ENABLED for a run that ran to its end or was stopped; DISABLED with no tick).
    pub fn operating_state(&self) -> &str {
        if self.faulted {
            "FAULT"
        } else {
            self.last_state.as_deref().unwrap_or("DISABLED")
        }
    }
}

/// What a run was and did besides its figures, as both paths know it.
#[derive(Clone, Debug)]
pub struct Counts<'a> {
    /// Scene name.
    pub scene: &'a str,
    /// Optimizer ticks the run was to have.
    pub ticks: u64,
    /// Optimizer ticks solved or held before it ended.
    pub ticks_run: u64,
    /// Optimizer period, s.
    pub dt: f64,
    /// Ticks per status (`solved`, `infeasible`, ...), the statuses that occurred.
    pub status_counts: Map<String, Value>,
    /// The task outputs' names, in the run's order.
    pub outputs: &'a [String],
    /// The suture task and its frame (`None`: a scene without one).
    pub suture: Option<(&'a str, &'a str)>,
}

/// The fields summary.json and report.json share, made from `f` and `c`: the one place
/// they are written.
pub fn common_fields(
    c: Counts<'_>,
    f: &Figures,
    joints: &[(String, Motion)],
    measured: bool,
) -> Map<String, Value> {
    let rot = if measured {
        f.rotation_measured()
    } else {
        f.rotation_commanded()
    };
    // The suture's figures, or null: a scene without a suture task has none to give.
    let suture = |v: Value| if c.suture.is_some() { v } else { Value::Null };
    let finite = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let task_outputs: Map<String, Value> = c
        .outputs
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let (lo, hi) = (f.output_lo.get(i), f.output_hi.get(i));
            let v = json!({"min": finite(lo.copied().unwrap_or(f64::NAN)),
                "max": finite(hi.copied().unwrap_or(f64::NAN))});
            (name.clone(), v)
        })
        .collect();
    let v = json!({
        "scene": c.scene,
        "ticks": c.ticks,
        "ticks_run": c.ticks_run,
        "dt_s": c.dt,
        "duration_s": c.ticks as f64 * c.dt,
        "status_counts": c.status_counts,
        "operating_state": f.operating_state(),
        "suture": c.suture.map(|(task, frame)| json!({"task": task, "frame": frame})),
        "max_drift_m": suture(json!(if measured { f.max_drift_measured } else { f.max_drift_commanded })),
        "max_drift_m_source": suture(json!(if measured { SOURCE_MEASURED } else { SOURCE_COMMANDED })),
        "commanded_max_drift_m": suture(json!(f.max_drift_commanded)),
        "rotation_rad": suture(json!(rot)),
        "rotation_deg": suture(json!(rot.to_degrees())),
        "commanded_rotation_deg": suture(json!(f.rotation_commanded().to_degrees())),
        "task_outputs": task_outputs,
        "joint_excursion": joints.iter().enumerate().map(|(j, (name, _))| {
            let (lo, hi) = (f.lo[j], f.hi[j]);
            (name.clone(), json!(if lo.is_finite() { hi - lo } else { 0.0 }))
        }).collect::<Map<_, _>>(),
        "joint_units": joints.iter().map(|(j, m)| (j.clone(), json!(m.unit()))).collect::<Map<_, _>>(),
        "solve_time_us": { "median": f.solve.quantile(0.5), "p99": f.solve.quantile(0.99), "max": f.solve.max() },
        "final_state": f.last_setpoint,
        "units": UNITS,
    });
    match v {
        Value::Object(m) => m,
        _ => Map::new(),
    }
}
