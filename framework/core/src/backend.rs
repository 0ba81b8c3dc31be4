//! What the runtime needs from a hardware backend (simulated or real motors), whatever
//! provides it: a plugin through the host, or Rust code in a test. Shaped after
//! ros2_control's hardware interface: configured once, activated / deactivated, and in the
//! real-time loop only `read` and `write`.

use crate::model::ModelError;
use fulcrum_types::{BackendShape, CommandMode};

/// A hardware backend as the runtime uses it. `read` and `write` are called from the
/// real-time loop and must neither block (beyond their own timeouts) nor allocate.
pub trait BackendModel: Send {
    /// Instance name (for messages).
    fn name(&self) -> &str;
    /// Channels and command mode.
    fn shape(&self) -> BackendShape;
    /// The command mode of one channel. One backend has one mode (its shape's); a group of
    /// backends (one per arm) may mix them: position drives on one arm, amplifiers behind
    /// the software PID on the other.
    fn channel_mode(&self, _channel: usize) -> CommandMode {
        self.shape().command_mode
    }
    /// Enables the drives.
    fn activate(&mut self) -> Result<(), ModelError>;
    /// Disables the drives.
    fn deactivate(&mut self) -> Result<(), ModelError>;
    /// Reads positions and velocities (SI) at time `t` after a period `dt`. Returns
    /// `Ok(true)` for fresh data, `Ok(false)` when nothing fresh arrived this cycle
    /// (silent bus); an error is a hardware fault.
    fn read(
        &mut self,
        t: f64,
        dt: f64,
        position: &mut [f64],
        velocity: &mut [f64],
    ) -> Result<bool, ModelError>;
    /// Writes commands (positions or efforts per the command mode).
    fn write(&mut self, t: f64, dt: f64, command: &[f64]) -> Result<(), ModelError>;
}
