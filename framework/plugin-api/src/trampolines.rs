//! The `extern "C"` functions the export macros put in a plugin's vtable. Each one checks
//! the shapes the host passed, runs the plugin's code under `catch_unwind`, and turns a
//! Rust `Err` or a panic into a status code and a message in the host's error buffer.
//! Not part of the public API (reached through the macros only).

use core::ffi::c_void;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::abi::*;
use crate::MatMut;
use crate::{
    Backend, ChainView, Measurement, Params, Plugin, PluginError, Robot, RobotOutput, Source, Task,
    TaskRows, TickView,
};

/// What an instance handle points to: the plugin, and the output names a task declared at
/// setup (kept here so that the plugin states them once, in its `TaskShape`).
struct Slot<T> {
    plugin: T,
    outputs: Vec<String>,
}

/// Copies `msg` (truncated at a char boundary) into the host's buffer.
///
/// # Safety
/// `err` is null or points to a valid buffer descriptor whose `ptr..ptr+cap` is writable.
pub unsafe fn write_error(err: *mut ErrorBuffer, msg: &str) {
    if err.is_null() {
        return;
    }
    // SAFETY: the host passes a valid buffer descriptor or null.
    unsafe {
        let e = &mut *err;
        if e.ptr.is_null() {
            return;
        }
        let mut n = msg.len().min(e.cap);
        while n > 0 && !msg.is_char_boundary(n) {
            n -= 1;
        }
        core::ptr::copy_nonoverlapping(msg.as_ptr(), e.ptr, n);
        e.len = n;
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic with a non-string payload".to_string()
    }
}

/// Runs `f` and converts its outcome into a status.
fn guard(err: *mut ErrorBuffer, f: impl FnOnce() -> Result<(), PluginError>) -> Status {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => STATUS_OK,
        Ok(Err(e)) => {
            // SAFETY: the host hands a valid buffer (or null) to every call.
            unsafe { write_error(err, &e.message) };
            STATUS_ERROR
        }
        Err(payload) => {
            // SAFETY: as above.
            unsafe { write_error(err, &panic_message(payload.as_ref())) };
            STATUS_PANIC
        }
    }
}

fn check(cond: bool, what: impl FnOnce() -> String) -> Result<(), PluginError> {
    if cond {
        Ok(())
    } else {
        Err(PluginError::new(what()))
    }
}

/// # Safety
/// `ptr` valid for `len` reads when `len > 0`.
unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if len == 0 || ptr.is_null() {
        &[]
    } else {
        core::slice::from_raw_parts(ptr, len)
    }
}

/// # Safety
/// `ptr` valid for `len` writes when `len > 0`.
unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if len == 0 || ptr.is_null() {
        &mut []
    } else {
        core::slice::from_raw_parts_mut(ptr, len)
    }
}

/// Builds the descriptor of plugin type `T`.
pub const fn descriptor<T: Plugin>(
    kind: u32,
    version: &'static str,
    vtable: *const c_void,
) -> PluginDescriptor {
    PluginDescriptor {
        header: AbiHeader {
            magic: MAGIC,
            abi_version: ABI_VERSION,
            descriptor_size: core::mem::size_of::<PluginDescriptor>() as u32,
        },
        kind,
        _reserved: 0,
        name: AbiStr::from_static(T::NAME),
        version: AbiStr::from_static(version),
        description: AbiStr::from_static(T::DESCRIPTION),
        params: T::PARAMS.as_ptr(),
        n_params: T::PARAMS.len(),
        create: create::<T>,
        destroy: destroy::<T>,
        reconfigure: reconfigure::<T>,
        vtable,
    }
}

/// The host's `n` parameter values as `T`'s declared parameters (refused unless `n` is
/// the number `T` declares).
///
/// # Safety
/// `params` points to `n` values valid for the call.
unsafe fn declared_params<'a, T: Plugin>(
    params: *const ParamValue,
    n: usize,
) -> Result<Params<'a>, PluginError> {
    check(n == T::PARAMS.len(), || {
        format!(
            "host passed {n} parameter values, plugin declares {}",
            T::PARAMS.len()
        )
    })?;
    Ok(Params::new(T::PARAMS, slice(params, n)))
}

unsafe extern "C" fn create<T: Plugin>(
    params: *const ParamValue,
    n: usize,
    out: *mut RawInstance,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let p = declared_params::<T>(params, n)?;
        let inst = T::create(&p)?;
        let slot = Slot {
            plugin: inst,
            outputs: Vec::new(),
        };
        *out = Box::into_raw(Box::new(slot)) as RawInstance;
        Ok(())
    })
}

unsafe extern "C" fn reconfigure<T: Plugin>(
    instance: RawInstance,
    params: *const ParamValue,
    n: usize,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let p = declared_params::<T>(params, n)?;
        inst::<T>(instance).reconfigure(&p)
    })
}

unsafe extern "C" fn destroy<T: Plugin>(instance: RawInstance, err: *mut ErrorBuffer) -> Status {
    guard(err, || {
        if !instance.is_null() {
            drop(Box::from_raw(instance as *mut Slot<T>));
        }
        Ok(())
    })
}

/// # Safety
/// `instance` was created by `create::<T>` and is not aliased during the call.
unsafe fn inst<'a, T>(instance: RawInstance) -> &'a mut T {
    &mut (*(instance as *mut Slot<T>)).plugin
}

/// # Safety
/// As [`inst`].
unsafe fn slot<'a, T>(instance: RawInstance) -> &'a mut Slot<T> {
    &mut *(instance as *mut Slot<T>)
}

// --- robots ----------------------------------------------------------------------------

/// The vtable of robot type `T`.
pub const fn robot_vtable<T: Robot>() -> RobotVTable {
    RobotVTable {
        shape: robot_shape::<T>,
        joint: robot_joint::<T>,
        actuator: robot_actuator::<T>,
        evaluate: robot_evaluate::<T>,
        frame: robot_frame::<T>,
    }
}

unsafe extern "C" fn robot_shape<T: Robot>(
    instance: RawInstance,
    out: *mut RobotShape,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let r = inst::<T>(instance);
        *out = RobotShape {
            joints: r.joints().len(),
            actuators: r.actuators().len(),
            frames: r.frames().len(),
        };
        Ok(())
    })
}

unsafe extern "C" fn robot_joint<T: Robot>(
    instance: RawInstance,
    index: usize,
    out: *mut CoordDesc,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let r = inst::<T>(instance);
        let j = r
            .joints()
            .get(index)
            .ok_or_else(|| PluginError::new(format!("no joint {index}")))?;
        *out = crate::coord_raw(j);
        Ok(())
    })
}

unsafe extern "C" fn robot_actuator<T: Robot>(
    instance: RawInstance,
    index: usize,
    out: *mut CoordDesc,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let r = inst::<T>(instance);
        let a = r
            .actuators()
            .get(index)
            .ok_or_else(|| PluginError::new(format!("no actuator {index}")))?;
        *out = crate::coord_raw(a);
        Ok(())
    })
}

unsafe extern "C" fn robot_evaluate<T: Robot>(
    instance: RawInstance,
    q: *const f64,
    n: usize,
    out: *mut RobotEvalRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let r = inst::<T>(instance);
        let nj = r.joints().len();
        let na = r.actuators().len();
        let o = &mut *out;
        check(n == nj, || {
            format!("state has {n} values, robot has {nj} joints")
        })?;
        check(o.jacobian.rows == 6 && o.jacobian.cols == nj, || {
            format!(
                "Jacobian buffer is {}×{}, expected 6×{nj}",
                o.jacobian.rows, o.jacobian.cols
            )
        })?;
        check(
            o.actuator_jacobian.rows == na && o.actuator_jacobian.cols == nj,
            || {
                format!(
                    "actuator Jacobian buffer is {}×{}, expected {na}×{nj}",
                    o.actuator_jacobian.rows, o.actuator_jacobian.cols
                )
            },
        )?;
        let nf = r.frames().len();
        let indices = slice(o.frame_indices, o.n_frames);
        check(indices.len() == o.n_frames, || {
            format!("{} frames asked for without their indices", o.n_frames)
        })?;
        if let Some(bad) = indices.iter().find(|&&k| k >= nf) {
            return Err(PluginError::new(format!(
                "frame {bad} asked for, robot publishes {nf}"
            )));
        }
        let mut output = RobotOutput {
            pose: slice_mut(o.pose, 16),
            jacobian: MatMut::from_raw(o.jacobian),
            actuators: slice_mut(o.actuators, na),
            actuator_jacobian: MatMut::from_raw(o.actuator_jacobian),
            frames: crate::FrameOutputs::new(
                indices,
                slice_mut(o.frame_poses, 16 * indices.len()),
                slice_mut(o.frame_jacobians, 6 * nj * indices.len()),
                nj,
            ),
        };
        r.evaluate(slice(q, n), &mut output)
    })
}

unsafe extern "C" fn robot_frame<T: Robot>(
    instance: RawInstance,
    index: usize,
    out: *mut FrameDesc,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let r = inst::<T>(instance);
        let name = r.frames().get(index).ok_or_else(|| {
            PluginError::new(format!(
                "no frame {index} (robot publishes {})",
                r.frames().len()
            ))
        })?;
        *out = FrameDesc {
            name: AbiStr::borrow(name),
        };
        Ok(())
    })
}

// --- tasks -----------------------------------------------------------------------------

/// The vtable of task type `T`.
pub const fn task_vtable<T: Task>() -> TaskVTable {
    TaskVTable {
        setup: task_setup::<T>,
        output_name: task_output_name::<T>,
        start: task_start::<T>,
        update: task_update::<T>,
    }
}

unsafe extern "C" fn task_setup<T: Task>(
    instance: RawInstance,
    chain: *const ChainInfoRaw,
    out: *mut TaskShapeRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let s = slot::<T>(instance);
        let view = ChainView::from_raw(&*chain);
        let shape = s.plugin.setup(&view)?;
        check(shape.cone_dims.len() <= MAX_CONES_PER_TASK, || {
            format!(
                "{} cones declared, at most {MAX_CONES_PER_TASK} per task",
                shape.cone_dims.len()
            )
        })?;
        check(shape.cone_dims.iter().all(|&d| d >= 1), || {
            "every cone needs dimension ≥ 1".to_string()
        })?;
        let mut raw = TaskShapeRaw {
            objective_rows: shape.objective_rows,
            inequality_rows: shape.inequality_rows,
            cones: shape.cone_dims.len(),
            outputs: shape.outputs.len(),
            bounds: shape.bounds as u8,
            ..TaskShapeRaw::default()
        };
        raw.cone_dims[..shape.cone_dims.len()].copy_from_slice(&shape.cone_dims);
        s.outputs = shape.outputs;
        *out = raw;
        Ok(())
    })
}

unsafe extern "C" fn task_output_name<T: Task>(
    instance: RawInstance,
    index: usize,
    out: *mut AbiStr,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let name = slot::<T>(instance)
            .outputs
            .get(index)
            .ok_or_else(|| PluginError::new(format!("no output {index}")))?;
        *out = AbiStr::borrow(name);
        Ok(())
    })
}

unsafe extern "C" fn task_start<T: Task>(
    instance: RawInstance,
    tick: *const TickInputRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let t = inst::<T>(instance);
        t.start(&TickView::from_raw(&*tick))
    })
}

unsafe extern "C" fn task_update<T: Task>(
    instance: RawInstance,
    tick: *const TickInputRaw,
    out: *mut TaskRowsRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let s = slot::<T>(instance);
        let o = &mut *out;
        let n_outputs = s.outputs.len();
        let t = &mut s.plugin;
        let mut rows = TaskRows {
            a: MatMut::from_raw(o.a),
            b: slice_mut(o.b, o.a.rows),
            w: slice_mut(o.w, o.a.rows),
            g: MatMut::from_raw(o.g),
            h: slice_mut(o.h, o.g.rows),
            c: MatMut::from_raw(o.c),
            d: slice_mut(o.d, o.c.rows),
            outputs: slice_mut(o.outputs, n_outputs),
            lower: slice_mut(o.lower, (*tick).dof),
            upper: slice_mut(o.upper, (*tick).dof),
        };
        t.update(&TickView::from_raw(&*tick), &mut rows)
    })
}

// --- sources ---------------------------------------------------------------------------

/// The vtable of input source type `T`.
pub const fn source_vtable<T: Source>() -> SourceVTable {
    SourceVTable {
        poll: source_poll::<T>,
    }
}

unsafe extern "C" fn source_poll<T: Source>(
    instance: RawInstance,
    t: f64,
    out: *mut OperatorRaw,
    fresh: *mut u8,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        check(!out.is_null() && !fresh.is_null(), || {
            "poll: null output buffer from the host".into()
        })?;
        *fresh = 0;
        if let Some(c) = inst::<T>(instance).poll(t)? {
            *out = OperatorRaw {
                state: 0,
                frame: c.frame.code(),
                twist: c.twist,
                clutch: u8::from(c.clutch),
                deadman: u8::from(c.deadman),
                _reserved: [0; 6],
                age: 0.0,
            };
            *fresh = 1;
        }
        Ok(())
    })
}

// --- backends --------------------------------------------------------------------------

/// The vtable of backend type `T`.
pub const fn backend_vtable<T: Backend>() -> BackendVTable {
    BackendVTable {
        configure: backend_configure::<T>,
        activate: backend_activate::<T>,
        deactivate: backend_deactivate::<T>,
        read: backend_read::<T>,
        write: backend_write::<T>,
    }
}

unsafe extern "C" fn backend_configure<T: Backend>(
    instance: RawInstance,
    chain: *const ChainInfoRaw,
    out: *mut BackendShapeRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let b = inst::<T>(instance);
        let shape = b.configure(&ChainView::from_raw(&*chain))?;
        *out = BackendShapeRaw {
            space: shape.space.code(),
            command_mode: shape.command_mode.code(),
            channels: shape.channels,
            hardware: u32::from(shape.hardware),
            _reserved: 0,
        };
        Ok(())
    })
}

unsafe extern "C" fn backend_activate<T: Backend>(
    instance: RawInstance,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || inst::<T>(instance).activate())
}

unsafe extern "C" fn backend_deactivate<T: Backend>(
    instance: RawInstance,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || inst::<T>(instance).deactivate())
}

unsafe extern "C" fn backend_read<T: Backend>(
    instance: RawInstance,
    t: f64,
    dt: f64,
    out: *mut MeasurementRaw,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || {
        let b = inst::<T>(instance);
        let o = &mut *out;
        let mut m = Measurement {
            position: slice_mut(o.position, o.channels),
            velocity: slice_mut(o.velocity, o.channels),
            stale: false,
        };
        let r = b.read(t, dt, &mut m);
        o.stale = m.stale as u8;
        if r.is_err() {
            o.fault = 1;
        }
        r
    })
}

unsafe extern "C" fn backend_write<T: Backend>(
    instance: RawInstance,
    t: f64,
    dt: f64,
    command: *const f64,
    n: usize,
    err: *mut ErrorBuffer,
) -> Status {
    guard(err, || inst::<T>(instance).write(t, dt, slice(command, n)))
}
