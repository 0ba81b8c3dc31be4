//! Minimal joint motion (Kapoor, Simaan & Taylor, eq 23) as a Fulcrum task plugin: one
//! objective row `ṡ_j ≈ 0` per joint, weighted by `linear_weight` (prismatic joints, s/m)
//! or `angular_weight` (angles, s/rad): the W_s of eq (25). Restricting it to one robot
//! lets a scene give each robot its own weights (the paper's W_s has 0.1π/180 for the LARS
//! angles and 0.01π/180 for the SLU's, per rad/s, in mm and rad).

use fulcrum_plugin_api::prelude::*;

/// W_s-weighted joint rates as small as possible (eq 23)
#[plugin(task)]
pub struct MinMotion {
    /// only this robot's joints (empty: every robot)
    #[param(default = "")]
    robot: String,
    /// weight of a prismatic joint's rate (the paper's 1 per mm/s)
    #[param(name = "linear_weight", unit = "s/m", default = 1e3, min = 0.0)]
    w_lin: f64,
    /// weight of an angle's rate (the paper's 0.1π/180 per rad/s for the LARS)
    #[param(name = "angular_weight", unit = "s/rad", default = 0.1 * core::f64::consts::PI / 180.0, min = 0.0)]
    w_ang: f64,
    /// (joint index, weight).
    #[state]
    joints: Vec<(usize, f64)>,
}

impl Task for MinMotion {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        for i in 0..chain.dof() {
            let j = chain.joint(i);
            if self.robot.is_empty() || j.robot == self.robot {
                let w = match j.motion {
                    Motion::Linear => self.w_lin,
                    Motion::Angular => self.w_ang,
                };
                self.joints.push((i, w));
            }
        }
        if self.joints.is_empty() {
            return Err(PluginError::new(format!(
                "no joints of a robot named `{}`",
                self.robot
            )));
        }
        Ok(TaskShape::objectives(self.joints.len()))
    }

    fn update(&mut self, _tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        for (r, &(i, w)) in self.joints.iter().enumerate() {
            rows.a.set(r, i, 1.0);
            rows.w[r] = w;
        }
        Ok(())
    }
}
