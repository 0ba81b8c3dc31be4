//! Joint position and speed limits (Kapoor, Simaan & Taylor, eqs 22 and 24) as rate
//! bounds for the coming tick: `max((s_lo − s)/ΔT, −ṡ_max) ≤ ṡ ≤ min((s_up − s)/ΔT, ṡ_max)`
//! per joint, with the scene's effective limits. For the SLU angles ṡ_max is ψ̇_max, which
//! gives the paper's `s_L,slu = −ψ̇_max ΔT`; for joints without a speed limit only the
//! position limits act.

use fulcrum_plugin_api::prelude::*;

/// joint position limits as rate bounds for the coming tick, and speed limits (eqs 22, 24)
#[plugin(task)]
pub struct JointLimits {
    /// bound only this robot's joints (empty: every robot)
    #[param(default = "")]
    robot: String,
    /// (joint index, lower, upper, max speed).
    #[state]
    joints: Vec<(usize, f64, f64, f64)>,
}

impl Task for JointLimits {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        for i in 0..chain.dof() {
            let j = chain.joint(i);
            if self.robot.is_empty() || j.robot == self.robot {
                self.joints.push((i, j.lower, j.upper, j.max_speed));
            }
        }
        if self.joints.is_empty() {
            return Err(PluginError::new(format!(
                "no joints of a robot named `{}`",
                self.robot
            )));
        }
        Ok(TaskShape::bounds())
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let q = tick.q();
        let dt = tick.dt();
        for &(i, lo, hi, vmax) in &self.joints {
            rows.lower[i] = ((lo - q[i]) / dt).max(-vmax);
            rows.upper[i] = ((hi - q[i]) / dt).min(vmax);
        }
        Ok(())
    }
}
