//! An input source plugin instance as a [`fulcrum_core::InputSource`]: the scene's
//! `[input] source = "<plugin>"`, polled by the optimizer loop once per tick. A call that
//! fails or panics is an error of the source (the runtime makes it a FAULT of the run);
//! after a panic the instance is poisoned and never called again.

use std::sync::Arc;

use fulcrum_core::{CommandFrame, InputSource, ModelError, OperatorCommand};
use fulcrum_plugin_api::abi::{OperatorRaw, SourceVTable};

use crate::loader::{Instance, Library, ParamValue, PluginKind};

/// An input source living in a plugin library.
pub struct PluginSource {
    name: String,
    instance: Instance,
    vtable: &'static SourceVTable,
}

/// A failure to make a source from a plugin.
pub type SourceError = crate::loader::InstanceError;

impl PluginSource {
    /// Creates the source from validated parameters.
    pub fn new(library: &Arc<Library>, values: &[ParamValue]) -> Result<Self, SourceError> {
        let instance = library.instantiate(PluginKind::Source, values)?;
        // SAFETY: kind checked; the library is never unloaded.
        let vtable: &'static SourceVTable = unsafe { &*(instance.vtable() as *const SourceVTable) };
        Ok(PluginSource {
            name: library.info.name.clone(),
            instance,
            vtable,
        })
    }
}

impl InputSource for PluginSource {
    fn name(&self) -> &str {
        &self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        let mut raw = OperatorRaw {
            state: 0,
            frame: CommandFrame::World.code(),
            twist: [0.0; 6],
            clutch: 0,
            deadman: 1,
            _reserved: [0; 6],
            age: 0.0,
        };
        let mut fresh = 0u8;
        let f = self.vtable.poll;
        // SAFETY: both outputs live for the call.
        self.instance
            .call("poll", |i, e| unsafe { f(i, t, &mut raw, &mut fresh, e) })
            .map_err(ModelError::from)?;
        if fresh == 0 {
            return Ok(None);
        }
        let frame = CommandFrame::try_from(raw.frame).map_err(|e| ModelError {
            call: "poll",
            message: format!("source `{}` sent an {e}", self.name),
            panicked: false,
        })?;
        Ok(Some(OperatorCommand {
            twist: raw.twist,
            frame,
            clutch: raw.clutch != 0,
            deadman: raw.deadman != 0,
        }))
    }
}
