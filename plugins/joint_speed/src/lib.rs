//! Actuator speed limits (Kapoor, Simaan & Taylor, eqs 19-21) as a Fulcrum task plugin,
//! generic over robots: for every actuator coordinate with a finite speed limit v_max
//! (from the robot's defaults or the scene's `actuator_limits`), the rows
//! `J_act ṡ ≥ −v_max` and `−J_act ṡ ≥ −v_max`, with J_act the actuator map's Jacobian
//! (for the SLU: the backbone lengths through J_lψ, eq 13). All `+` rows come first, then
//! all `−` rows (H_t = (I, −I)ᵀ, eq 21).

use fulcrum_plugin_api::prelude::*;

/// actuator speed limits through each robot's actuator map (eqs 19-21)
#[plugin(task)]
pub struct JointSpeed {
    /// limit only this robot's actuators (empty: every robot)
    #[param(default = "")]
    robot: String,
    /// (actuator index, v_max).
    #[state]
    limited: Vec<(usize, f64)>,
}

impl Task for JointSpeed {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        let mut found_robot = self.robot.is_empty();
        for i in 0..chain.n_actuators() {
            let a = chain.actuator(i);
            if !self.robot.is_empty() && a.robot != self.robot {
                continue;
            }
            found_robot = true;
            if a.max_speed.is_finite() {
                self.limited.push((i, a.max_speed));
            }
        }
        if !found_robot {
            return Err(PluginError::new(format!(
                "no actuators of a robot named `{}`",
                self.robot
            )));
        }
        Ok(TaskShape::inequalities(2 * self.limited.len()))
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let ja = tick.actuator_jacobian();
        let k = self.limited.len();
        // Column by column (contiguous slices, one range check per column).
        for c in 0..tick.dof() {
            let jc = ja.col(c);
            let gc = rows.g.col_mut(c);
            for (r, &(a, _)) in self.limited.iter().enumerate() {
                gc[r] = jc[a];
                gc[k + r] = -jc[a];
            }
        }
        for (r, &(_, vmax)) in self.limited.iter().enumerate() {
            rows.h[r] = -vmax;
            rows.h[k + r] = -vmax;
        }
        Ok(())
    }
}
