//! What the runtime needs from an operator's input source (a recorded stream, a keyboard,
//! a master, a console over the network), whatever provides it.

use crate::model::ModelError;
use fulcrum_types::OperatorCommand;

/// A source of operator commands. `poll` is called by the optimizer loop once per tick
/// and must never block: a source fed by its own thread (a keyboard, a network
/// subscriber) hands its latest command over through a latest-value cell and `poll` only
/// reads it; a recorded source answers from memory on the run's clock.
pub trait InputSource: Send {
    /// Instance name (for messages).
    fn name(&self) -> &str;
    /// The command that arrived since the last poll, at run time `t` (s), if any
    /// (`Ok(None)`: nothing fresh). An error is a failure of the source itself.
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError>;
    /// The command for tool `tool` (an index into the scene's `[input] tools`) that
    /// arrived since the last poll of that tool. A scene of several tools polls each one
    /// once per tick; a source of one stream (a plugin, a recording without a `tool`
    /// column) drives the first tool only, which is this default.
    fn poll_tool(&mut self, t: f64, tool: usize) -> Result<Option<OperatorCommand>, ModelError> {
        if tool == 0 {
            self.poll(t)
        } else {
            Ok(None)
        }
    }
}
