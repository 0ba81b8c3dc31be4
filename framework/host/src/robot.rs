//! A robot plugin instance as a [`fulcrum_core::RobotModel`].

use std::sync::Arc;

use fulcrum_core::{Coord, ModelError, Motion, RobotEval, RobotModel};
use fulcrum_plugin_api::abi::{self, CoordDesc, MatMutRaw, RobotEvalRaw, RobotShape, RobotVTable};

use crate::loader::{CallError, Instance, Library, ParamValue, PluginKind};

/// A robot living in a plugin library.
pub struct PluginRobot {
    instance: Instance,
    vtable: &'static RobotVTable,
    joints: Vec<Coord>,
    actuators: Vec<Coord>,
    frames: Vec<String>,
}

fn coord(d: &CoordDesc) -> Result<Coord, String> {
    // SAFETY: the plugin keeps its names alive while the instance lives; copied now.
    let name = unsafe { d.name.as_str() }
        .map_err(|e| format!("coordinate name is not UTF-8: {e}"))?
        .to_string();
    let motion = Motion::try_from(d.motion).map_err(|e| format!("coordinate `{name}`: {e}"))?;
    Ok(Coord {
        name,
        motion,
        lower: d.lower,
        upper: d.upper,
        max_speed: d.max_speed,
    })
}

/// Failure to make a robot from a plugin.
pub type RobotError = crate::loader::InstanceError;

impl PluginRobot {
    /// Creates a robot instance from validated parameters.
    pub fn new(library: &Arc<Library>, values: &[ParamValue]) -> Result<Self, RobotError> {
        let mut instance = library.instantiate(PluginKind::Robot, values)?;
        // SAFETY: the kind was checked, so the vtable is a RobotVTable of a library that
        // is never unloaded.
        let vtable: &'static RobotVTable = unsafe { &*(instance.vtable() as *const RobotVTable) };
        let mut shape = RobotShape::default();
        // SAFETY: valid instance and out pointer.
        instance
            .call("shape", |i, e| unsafe { (vtable.shape)(i, &mut shape, e) })
            .map_err(RobotError::Call)?;
        let mut read = |count: usize, call: &'static str| -> Result<Vec<Coord>, RobotError> {
            let mut v = Vec::with_capacity(count);
            for k in 0..count {
                let mut d = CoordDesc {
                    name: abi::AbiStr::EMPTY,
                    motion: 0,
                    _reserved: 0,
                    lower: 0.0,
                    upper: 0.0,
                    max_speed: 0.0,
                };
                let f = if call == "joint" {
                    vtable.joint
                } else {
                    vtable.actuator
                };
                // SAFETY: valid instance and out pointer.
                instance
                    .call(call, |i, e| unsafe { f(i, k, &mut d, e) })
                    .map_err(RobotError::Call)?;
                v.push(coord(&d).map_err(|message| {
                    RobotError::Call(CallError {
                        plugin: library.info.name.clone(),
                        path: library.info.path.clone(),
                        call,
                        message,
                        panicked: false,
                    })
                })?);
            }
            Ok(v)
        };
        let joints = read(shape.joints, "joint")?;
        let actuators = read(shape.actuators, "actuator")?;
        let frames = (0..shape.frames)
            .map(|k| read_frame(&mut instance, vtable, k))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PluginRobot {
            instance,
            vtable,
            joints,
            actuators,
            frames,
        })
    }

    /// The library it comes from.
    pub fn library(&self) -> &Arc<Library> {
        self.instance.library()
    }
}

/// Name of published frame `k`: UTF-8, not empty, of letters, digits and `_ - .` only (it
/// becomes part of a name a scene writes: `arm.panda_link4`).
fn read_frame(
    instance: &mut Instance,
    vtable: &'static RobotVTable,
    k: usize,
) -> Result<String, RobotError> {
    let mut d = abi::FrameDesc {
        name: abi::AbiStr::EMPTY,
    };
    // SAFETY: valid instance and out pointer.
    instance
        .call("frame", |i, e| unsafe { (vtable.frame)(i, k, &mut d, e) })
        .map_err(RobotError::Call)?;
    let library = instance.library();
    let refuse = |message: String| {
        RobotError::Call(CallError {
            plugin: library.info.name.clone(),
            path: library.info.path.clone(),
            call: "frame",
            message,
            panicked: false,
        })
    };
    // SAFETY: the plugin keeps its names alive while the instance lives; copied now.
    let name = unsafe { d.name.as_str() }
        .map_err(|e| refuse(format!("frame {k}: name is not UTF-8: {e}")))?
        .to_string();
    let ok = |c: char| c.is_ascii_alphanumeric() || "_-.".contains(c);
    if name.is_empty() || name.len() > 128 || !name.chars().all(ok) {
        return Err(refuse(format!(
            "frame {k} is named `{}`: a frame's name is 1 to 128 letters, digits, `_`, `-` or `.`",
            name.escape_debug()
        )));
    }
    Ok(name)
}

impl RobotModel for PluginRobot {
    fn joints(&self) -> &[Coord] {
        &self.joints
    }
    fn actuators(&self) -> &[Coord] {
        &self.actuators
    }
    fn frames(&self) -> &[String] {
        &self.frames
    }
    fn evaluate(&mut self, q: &[f64], out: &mut RobotEval) -> Result<(), ModelError> {
        // Plugins write only their non-zeros. (Slice fills: `DMatrix::fill` goes element by
        // element.)
        out.jacobian.as_mut_slice().fill(0.0);
        out.actuator_jacobian.as_mut_slice().fill(0.0);
        out.frame_jacobians.fill(0.0);
        // A frame the plugin leaves unwritten reads NaN, which the chain refuses by name,
        // instead of a zero matrix taken for a rotation.
        out.frame_poses.fill(f64::NAN);
        let mut raw = RobotEvalRaw {
            pose: out.pose.as_mut_ptr(),
            jacobian: MatMutRaw {
                ptr: out.jacobian.as_mut_ptr(),
                rows: out.jacobian.nrows(),
                cols: out.jacobian.ncols(),
                col_stride: out.jacobian.nrows(),
            },
            actuators: out.actuators.as_mut_ptr(),
            actuator_jacobian: MatMutRaw {
                ptr: out.actuator_jacobian.as_mut_ptr(),
                rows: out.actuator_jacobian.nrows(),
                cols: out.actuator_jacobian.ncols(),
                col_stride: out.actuator_jacobian.nrows(),
            },
            n_frames: out.frame_indices.len(),
            frame_indices: out.frame_indices.as_ptr(),
            frame_poses: out.frame_poses.as_mut_ptr(),
            frame_jacobians: out.frame_jacobians.as_mut_ptr(),
        };
        let f = self.vtable.evaluate;
        // SAFETY: every pointer refers to `out`'s buffers, sized by `RobotEval::new`.
        self.instance
            .call("evaluate", |i, e| unsafe {
                f(i, q.as_ptr(), q.len(), &mut raw, e)
            })
            .map_err(|e| ModelError {
                call: e.call,
                message: e.to_string(),
                panicked: e.panicked,
            })
    }
}
