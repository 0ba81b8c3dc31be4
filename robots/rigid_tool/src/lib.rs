//! The "equivalent bent rigid tool" of Fig. 6b of Kapoor, Simaan & Taylor (ICAR 2005) as a
//! Fulcrum robot plugin: the SLU frozen at one configuration `(theta_l, delta)`, i.e. a
//! fixed transform `T_base_tool` with no joints and no actuators. It publishes its shaft's
//! ends, `shaft_start` (its base) and `shaft_end` (its tip).

use fulcrum_continuum::Segment;
use fulcrum_plugin_api::prelude::*;

/// bent rigid tool: the SLU frozen at (theta_l, delta), 0 DoF (Fig. 6b)
#[plugin(robot, init = freeze)]
pub struct RigidTool {
    /// frozen bending angle θL (π/2 is straight)
    #[param(unit = "rad", default = core::f64::consts::FRAC_PI_4, min = 0.0, max = core::f64::consts::PI)]
    theta_l: f64,
    /// frozen bending-plane angle δ
    #[param(unit = "rad", default = 0.0)]
    delta: f64,
    /// backbone length L
    #[param(unit = "m", default = 0.045, positive)]
    length: f64,
    /// pitch radius r of the SLU it copies (shape only)
    #[param(unit = "m", default = 0.010, positive)]
    pitch_radius: f64,
    /// backbones k of the SLU it copies
    #[param(default = 3, min = 3, max = 64)]
    backbones: usize,
    /// The fixed `T_base_tool`.
    #[state]
    pub pose: Pose,
    #[state]
    frames: Vec<String>,
}

impl RigidTool {
    fn freeze(&mut self) -> Result<(), PluginError> {
        let segment = Segment {
            length: self.length,
            pitch_radius: self.pitch_radius,
            backbones: self.backbones,
        };
        let e = segment.evaluate(self.theta_l, self.delta);
        self.pose = Pose {
            rotation: e.rotation,
            translation: e.position,
        };
        self.frames = vec!["shaft_start".into(), "shaft_end".into()];
        Ok(())
    }
}

impl Robot for RigidTool {
    fn joints(&self) -> &[Coord] {
        &[]
    }
    fn actuators(&self) -> &[Coord] {
        &[]
    }
    fn evaluate(&self, _q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {
        out.set_pose(&self.pose);
        // Its shaft's ends: the base (where it leaves its holder) and the tip. No joints,
        // so their Jacobians (6 × 0) are empty.
        for a in 0..out.frames.len() {
            let end = if out.frames.indices()[a] == 0 {
                Pose::IDENTITY
            } else {
                self.pose
            };
            end.write_column_major(out.frames.get_mut(a).0);
        }
        Ok(())
    }
    fn frames(&self) -> &[String] {
        &self.frames
    }
}
