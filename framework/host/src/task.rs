//! A task/constraint plugin instance as a [`fulcrum_core::TaskModel`].

use std::sync::Arc;

use fulcrum_core::{Chain, Coord, ModelError, TaskModel, TaskRows, TaskShape, TickData};
use fulcrum_plugin_api::abi::{
    self, AbiStr, ChainInfoRaw, CoordDesc, FrameDesc, MatMutRaw, MatRefRaw, TaskRowsRaw,
    TaskShapeRaw, TaskVTable, TickInputRaw,
};

use crate::loader::{Instance, Library, ParamValue, PluginKind};

/// The chain described in ABI terms; owns the strings the raw view points into.
pub struct ChainDescription {
    joints: Vec<CoordDesc>,
    actuators: Vec<CoordDesc>,
    frames: Vec<FrameDesc>,
    joint_robots: Vec<AbiStr>,
    actuator_robots: Vec<AbiStr>,
    _names: Vec<String>,
    dt: f64,
    start: Vec<f64>,
}

fn desc(c: &Coord, name: &str) -> CoordDesc {
    CoordDesc {
        name: AbiStr::borrow(name),
        motion: c.motion.code(),
        _reserved: 0,
        lower: c.lower,
        upper: c.upper,
        max_speed: c.max_speed,
    }
}

// SAFETY: the raw views point into the description's own vectors, which it never
// changes after construction; sharing it between threads reads immutable data only.
unsafe impl Send for ChainDescription {}
unsafe impl Sync for ChainDescription {}

impl ChainDescription {
    /// Describes `chain` (with its effective limits) and the start state for tasks and
    /// backends.
    pub fn new(chain: &Chain, dt: f64, start: &[f64]) -> Self {
        let all: Vec<usize> = (0..chain.dof()).collect();
        Self::of_joints(chain, dt, start, &all, true)
    }

    /// The view one backend of several has: only the joints it drives (state indices, in
    /// its channels' order), no actuators (the servo drives joints only), every frame.
    pub fn for_backend(chain: &Chain, dt: f64, start: &[f64], joints: &[usize]) -> Self {
        Self::of_joints(chain, dt, start, joints, false)
    }

    fn of_joints(
        chain: &Chain,
        dt: f64,
        start: &[f64],
        selected: &[usize],
        with_actuators: bool,
    ) -> Self {
        // All strings first, so that the AbiStr views below point into a vector that no
        // longer moves.
        let mut names: Vec<String> = Vec::new();
        names.extend(selected.iter().map(|&j| chain.joints()[j].name.clone()));
        let actuators: &[fulcrum_core::Coord] = if with_actuators {
            chain.actuators()
        } else {
            &[]
        };
        names.extend(actuators.iter().map(|c| c.name.clone()));
        names.extend(chain.frames().iter().map(|f| f.name.clone()));
        names.extend(chain.links().iter().map(|l| l.name.clone()));
        let nj = selected.len();
        let na = actuators.len();
        let nf = chain.frames().len();
        let robot_name = |li: usize| AbiStr::borrow(&names[nj + na + nf + li]);
        let mut joint_robots = vec![AbiStr::EMPTY; nj];
        let mut actuator_robots = vec![AbiStr::EMPTY; na];
        for li in 0..chain.links().len() {
            let range = chain.link_joint_range(li);
            for (k, j) in selected.iter().enumerate() {
                if range.contains(j) {
                    joint_robots[k] = robot_name(li);
                }
            }
            if with_actuators {
                for a in chain.link_actuator_range(li) {
                    actuator_robots[a] = robot_name(li);
                }
            }
        }
        let joints = selected
            .iter()
            .enumerate()
            .map(|(k, &j)| desc(&chain.joints()[j], &names[k]))
            .collect();
        let actuators = actuators
            .iter()
            .enumerate()
            .map(|(i, c)| desc(c, &names[nj + i]))
            .collect();
        let frames = (0..nf)
            .map(|i| FrameDesc {
                name: AbiStr::borrow(&names[nj + na + i]),
            })
            .collect();
        ChainDescription {
            joints,
            actuators,
            frames,
            joint_robots,
            actuator_robots,
            _names: names,
            dt,
            start: selected.iter().map(|&j| start[j]).collect(),
        }
    }

    /// The frames' names, in index order.
    pub fn frame_names(&self) -> Vec<String> {
        self.frames
            .iter()
            // SAFETY: the names point into `_names`, alive while `self` is.
            .map(|f| unsafe { f.name.as_str() }.unwrap_or("?").to_string())
            .collect()
    }

    /// The raw view (valid while `self` lives).
    pub fn raw(&self) -> ChainInfoRaw {
        ChainInfoRaw {
            dof: self.joints.len(),
            dt: self.dt,
            joints: self.joints.as_ptr(),
            n_actuators: self.actuators.len(),
            actuators: self.actuators.as_ptr(),
            n_frames: self.frames.len(),
            frames: self.frames.as_ptr(),
            joint_robots: self.joint_robots.as_ptr(),
            actuator_robots: self.actuator_robots.as_ptr(),
            start: self.start.as_ptr(),
        }
    }
}

/// A failure to make a task from a plugin.
pub type TaskError = crate::loader::InstanceError;

/// A task living in a plugin library.
pub struct PluginTask {
    instance: Instance,
    vtable: &'static TaskVTable,
    shape: TaskShape,
    /// The validated parameters in force, in declaration order.
    values: Vec<ParamValue>,
    /// The chain as the task saw it, for a live change's checks.
    chain: Arc<ChainDescription>,
}

fn mat_mut(m: &mut nalgebra::DMatrix<f64>) -> MatMutRaw {
    MatMutRaw {
        ptr: m.as_mut_ptr(),
        rows: m.nrows(),
        cols: m.ncols(),
        col_stride: m.nrows(),
    }
}

fn tick_raw(t: &TickData) -> TickInputRaw {
    TickInputRaw {
        t: t.t,
        dt: t.dt,
        tick: t.tick,
        q: t.q.as_ptr(),
        dof: t.q.len(),
        n_frames: t.n_frames,
        poses: t.poses.as_ptr(),
        jacobians: t.jacobians.as_ptr(),
        actuators: t.actuators.as_ptr(),
        n_actuators: t.actuators.len(),
        actuator_jacobian: MatRefRaw {
            ptr: t.actuator_jacobian.as_ptr(),
            rows: t.actuator_jacobian.nrows(),
            cols: t.actuator_jacobian.ncols(),
            col_stride: t.actuator_jacobian.nrows(),
        },
        operator: fulcrum_plugin_api::abi::OperatorRaw::from_input(&t.operator),
    }
}

impl PluginTask {
    /// Creates a task from validated parameters and lets it see the chain.
    pub fn new(
        library: &Arc<Library>,
        values: &[ParamValue],
        chain: &Arc<ChainDescription>,
    ) -> Result<Self, TaskError> {
        let mut instance = library.instantiate(PluginKind::Task, values)?;
        // SAFETY: kind checked; the library is never unloaded.
        let vtable: &'static TaskVTable = unsafe { &*(instance.vtable() as *const TaskVTable) };
        let raw_chain = chain.raw();
        let mut shape = TaskShapeRaw::default();
        // SAFETY: valid instance, chain view alive for the call, out pointer valid.
        instance
            .call("setup", |i, e| unsafe {
                (vtable.setup)(i, &raw_chain, &mut shape, e)
            })
            .map_err(TaskError::Call)?;
        let mut outputs = Vec::with_capacity(shape.outputs);
        for k in 0..shape.outputs {
            let mut s = AbiStr::EMPTY;
            // SAFETY: as above.
            instance
                .call("output_name", |i, e| unsafe {
                    (vtable.output_name)(i, k, &mut s, e)
                })
                .map_err(TaskError::Call)?;
            // SAFETY: the name lives in the instance; copied now.
            let name = unsafe { s.as_str() }.unwrap_or("?").to_string();
            outputs.push(name);
        }
        let cones = shape.cones.min(abi::MAX_CONES_PER_TASK);
        Ok(PluginTask {
            values: values.to_vec(),
            chain: Arc::clone(chain),
            instance,
            vtable,
            shape: TaskShape {
                objective_rows: shape.objective_rows,
                inequality_rows: shape.inequality_rows,
                cone_dims: shape.cone_dims[..cones].to_vec(),
                bounds: shape.bounds != 0,
                outputs,
            },
        })
    }
}

impl PluginTask {
    /// A live change validated by the scene's rules and by a scratch instance (which says
    /// the QP's shape stays): the parameter's index and the whole new value set, nothing
    /// applied. A frame parameter does not change live: the task would re-anchor on
    /// another frame at once, and the robot jump to follow it (16.6 mm of d1 in one tick
    /// when a suture's frame moved to the LARS tool).
    fn validate_change(
        &self,
        parameter: &str,
        value: &str,
    ) -> Result<(usize, Vec<crate::loader::ParamValue>), String> {
        let library = Arc::clone(self.instance.library());
        let info = &library.info;
        let Some(index) = info.params.iter().position(|p| p.name == parameter) else {
            let names: Vec<&str> = info.params.iter().map(|p| p.name.as_str()).collect();
            return Err(format!(
                "plugin `{}` has no parameter `{parameter}`; one of: {}",
                info.name,
                names.join(", ")
            ));
        };
        if matches!(
            info.params[index].ty,
            crate::loader::ParamType::Frame | crate::loader::ParamType::Frames
        ) {
            return Err(format!(
                "`{parameter}` names the frame the task acts on: it does not change while \
                 running (the task would re-anchor on another frame and the robot jump to it); \
                 stop the run and change the scene"
            ));
        }
        // The scene's own rules (unit, dimension, bounds, choices), on a one-line
        // document `parameter = value`.
        let src = crate::scene::Source {
            path: std::path::PathBuf::from("live change"),
            text: format!("{parameter} = {value}"),
        };
        let entries = crate::scene::parse_entries(&src)
            .map_err(|e| format!("`{parameter} = {value}` is not a TOML value: {e}"))?;
        let frames = self.chain.frame_names();
        // The other parameters keep the values in force: as defaults here, so that a
        // parameter without a declared default (a fixture's `shape`) does not refuse a
        // change of another one.
        let specs: Vec<crate::loader::ParamSpec> = info
            .params
            .iter()
            .zip(&self.values)
            .map(|(s, v)| crate::loader::ParamSpec {
                default: Some(v.clone()),
                ..s.clone()
            })
            .collect();
        let validated =
            crate::params::validate_params(&src, &info.name, &specs, &entries, 0..0, Some(&frames))
                .map_err(|d| match &d.help {
                    Some(h) => format!("{} ({h})", d.message),
                    None => d.message.clone(),
                })?;
        let mut values = self.values.clone();
        values[index] = validated[index].clone();
        // A change may not change the QP's shape under a running controller: a scratch
        // instance with the new values says what the shape would be.
        let scratch = PluginTask::new(&library, &values, &self.chain).map_err(|e| match e {
            TaskError::Load(l) => l.to_string(),
            TaskError::Call(c) => c.to_string(),
        })?;
        let (a, b) = (&scratch.shape, &self.shape);
        if a.objective_rows != b.objective_rows
            || a.inequality_rows != b.inequality_rows
            || a.cone_dims != b.cone_dims
            || a.bounds != b.bounds
            || a.outputs != b.outputs
        {
            return Err(format!(
                "`{parameter}` = {value} changes the task's shape ({} objective, {} inequality rows → {}, {}): not while running",
                b.objective_rows, b.inequality_rows, a.objective_rows, a.inequality_rows
            ));
        }
        Ok((index, values))
    }

    /// The value at `index` of `values` as the change's answer shows it (SI, with unit).
    fn shown(&self, index: usize, values: &[crate::loader::ParamValue]) -> String {
        let unit = self.instance.library().info.params[index].unit();
        if unit.is_empty() {
            format!("{}", values[index])
        } else {
            format!("{} {unit}", values[index])
        }
    }
}

impl TaskModel for PluginTask {
    fn shape(&self) -> &TaskShape {
        &self.shape
    }

    fn set_parameter(&mut self, parameter: &str, value: &str) -> Result<String, String> {
        let (index, values) = self.validate_change(parameter, value)?;
        self.instance
            .reconfigure(&values)
            .map_err(|e| e.to_string())?;
        let shown = self.shown(index, &values);
        self.values = values;
        Ok(shown)
    }

    fn parameter_text(&self, parameter: &str) -> Option<String> {
        let info = &self.instance.library().info;
        let index = info.params.iter().position(|p| p.name == parameter)?;
        // ParamValue's display is the scene's syntax for each kind, numbers in SI.
        Some(self.values[index].to_string())
    }

    fn check_parameter(&self, parameter: &str, value: &str) -> Result<String, String> {
        let (index, values) = self.validate_change(parameter, value)?;
        Ok(self.shown(index, &values))
    }

    fn start(&mut self, tick: &TickData) -> Result<(), ModelError> {
        let raw = tick_raw(tick);
        let f = self.vtable.start;
        // SAFETY: the tick view points into `tick`, alive for the call.
        self.instance
            .call("start", |i, e| unsafe { f(i, &raw, e) })
            .map_err(ModelError::from)
    }

    fn update(&mut self, tick: &TickData, rows: &mut TaskRows) -> Result<(), ModelError> {
        let raw = tick_raw(tick);
        let mut out = TaskRowsRaw {
            a: mat_mut(&mut rows.a),
            b: rows.b.as_mut_ptr(),
            w: rows.w.as_mut_ptr(),
            g: mat_mut(&mut rows.g),
            h: rows.h.as_mut_ptr(),
            c: mat_mut(&mut rows.c),
            d: rows.d.as_mut_ptr(),
            outputs: rows.outputs.as_mut_ptr(),
            lower: rows.lower.as_mut_ptr(),
            upper: rows.upper.as_mut_ptr(),
        };
        let f = self.vtable.update;
        // SAFETY: every pointer refers to `rows`' buffers, sized from the shape.
        self.instance
            .call("update", |i, e| unsafe { f(i, &raw, &mut out, e) })
            .map_err(ModelError::from)
    }
}
