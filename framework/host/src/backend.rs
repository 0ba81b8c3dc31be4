//! A backend plugin instance as a [`fulcrum_core::BackendModel`].

use std::sync::Arc;

use fulcrum_core::{BackendModel, BackendShape, CommandMode, ModelError, Space};
use fulcrum_plugin_api::abi::{BackendShapeRaw, BackendVTable, MeasurementRaw};

use crate::loader::{CallError, Instance, Library, LoadError, ParamValue, PluginKind};
use crate::task::ChainDescription;

/// A failure to make a backend from a plugin.
#[derive(Debug, Clone, PartialEq)]
pub enum BackendError {
    /// Not a backend plugin.
    Load(LoadError),
    /// A call into the plugin failed.
    Call(CallError),
    /// The plugin declared something unusable.
    Shape(String),
}

impl std::fmt::Display for BackendError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BackendError::Load(e) => e.fmt(f),
            BackendError::Call(e) => e.fmt(f),
            BackendError::Shape(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for BackendError {}

/// A backend living in a plugin library.
pub struct PluginBackend {
    name: String,
    instance: Instance,
    vtable: &'static BackendVTable,
    shape: BackendShape,
}

impl PluginBackend {
    /// Creates the backend from validated parameters and configures it for the chain.
    pub fn new(
        name: &str,
        library: &Arc<Library>,
        values: &[ParamValue],
        chain: &ChainDescription,
    ) -> Result<Self, BackendError> {
        library
            .expect_kind(PluginKind::Backend)
            .map_err(BackendError::Load)?;
        let mut instance = library.create(values).map_err(BackendError::Call)?;
        // SAFETY: kind checked; the library is never unloaded.
        let vtable: &'static BackendVTable =
            unsafe { &*(instance.vtable() as *const BackendVTable) };
        let raw_chain = chain.raw();
        let mut raw = BackendShapeRaw::default();
        // SAFETY: valid instance; the chain view lives for the call.
        instance
            .call("configure", |i, e| unsafe {
                (vtable.configure)(i, &raw_chain, &mut raw, e)
            })
            .map_err(BackendError::Call)?;
        let declared = |e: fulcrum_plugin_api::CodeError| {
            BackendError::Shape(format!("backend `{name}` declared an {e}"))
        };
        let space = Space::try_from(raw.space).map_err(declared)?;
        let command_mode = CommandMode::try_from(raw.command_mode).map_err(declared)?;
        Ok(PluginBackend {
            name: name.to_string(),
            instance,
            vtable,
            shape: BackendShape {
                space,
                command_mode,
                channels: raw.channels,
                hardware: raw.hardware != 0,
            },
        })
    }
}

impl BackendModel for PluginBackend {
    fn name(&self) -> &str {
        &self.name
    }
    fn shape(&self) -> BackendShape {
        self.shape
    }
    fn activate(&mut self) -> Result<(), ModelError> {
        let f = self.vtable.activate;
        // SAFETY: valid instance.
        self.instance
            .call("activate", |i, e| unsafe { f(i, e) })
            .map_err(ModelError::from)
    }
    fn deactivate(&mut self) -> Result<(), ModelError> {
        let f = self.vtable.deactivate;
        // SAFETY: valid instance.
        self.instance
            .call("deactivate", |i, e| unsafe { f(i, e) })
            .map_err(ModelError::from)
    }
    fn read(
        &mut self,
        t: f64,
        dt: f64,
        position: &mut [f64],
        velocity: &mut [f64],
    ) -> Result<bool, ModelError> {
        let mut raw = MeasurementRaw {
            position: position.as_mut_ptr(),
            velocity: velocity.as_mut_ptr(),
            channels: position.len().min(velocity.len()),
            stale: 0,
            fault: 0,
        };
        let f = self.vtable.read;
        // SAFETY: the buffers belong to the caller and hold `channels` values.
        self.instance
            .call("read", |i, e| unsafe { f(i, t, dt, &mut raw, e) })
            .map_err(ModelError::from)?;
        Ok(raw.stale == 0)
    }
    fn write(&mut self, t: f64, dt: f64, command: &[f64]) -> Result<(), ModelError> {
        let f = self.vtable.write;
        // SAFETY: `command` lives for the call.
        self.instance
            .call("write", |i, e| unsafe {
                f(i, t, dt, command.as_ptr(), command.len(), e)
            })
            .map_err(ModelError::from)
    }
}

impl Drop for PluginBackend {
    fn drop(&mut self) {
        // Drives off when Fulcrum lets go of them, whatever happened before.
        let _ = self.deactivate();
    }
}
