//! Twist tracking as a Fulcrum task plugin: the frame's world-frame twist `[v; ω]` (v of
//! its origin) tracks a constant desired twist, six weighted objective rows `J ṡ ≈ [v_d; ω_d]`.
//! The generic Cartesian-velocity objective of teleoperation (a master's commanded
//! velocity) or of a scripted approach; the suture task is the special case v_d = 0 with
//! ω_d along the start z axis and a drift bound.

use fulcrum_plugin_api::prelude::*;

/// track a constant world-frame twist [v; ω] of a frame
#[plugin(task)]
pub struct Twist {
    /// the frame whose twist is tracked
    #[param(default = "gripper")]
    frame: Frame,
    /// desired velocity of the frame origin, world frame
    #[param(unit = "m/s", default = [0.0; 3])]
    linear: [f64; 3],
    /// desired angular velocity, world frame
    #[param(unit = "rad/s", default = [0.0; 3])]
    angular: [f64; 3],
    /// weight of the v rows
    #[param(unit = "s/m", default = 1e6, min = 0.0)]
    weight_linear: f64,
    /// weight of the ω rows
    #[param(unit = "s/rad", default = 1e3, min = 0.0)]
    weight_angular: f64,
}

impl Task for Twist {
    fn setup(&mut self, _chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        Ok(TaskShape::objectives(6))
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let j = tick.jacobian(self.frame);
        for r in 0..6 {
            for c in 0..tick.dof() {
                rows.a.set(r, c, j.get(r, c));
            }
            (rows.b[r], rows.w[r]) = if r < 3 {
                (self.linear[r], self.weight_linear)
            } else {
                (self.angular[r - 3], self.weight_angular)
            };
        }
        Ok(())
    }
}
