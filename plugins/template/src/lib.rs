//! Template robot plugin: a one-joint linear stage that moves its tool along a fixed
//! axis. `fulcrum new robot NAME` writes a crate like this one; every Fulcrum plugin has
//! the same two parts:
//!
//! 1. a struct under `#[plugin(KIND)]` whose fields are its parameters: each field's doc
//!    comment is the parameter's description, `#[param(...)]` gives its unit, default and
//!    bounds, and the host checks the scene against them (units converted to SI) before
//!    the plugin sees anything. Fields marked `#[state]` are the instance's own data;
//!    `init` names a method run once the parameters are in. The struct's doc comment is
//!    the plugin's description, and `#[plugin]` also exports the library's descriptor;
//! 2. the trait of its kind: [`Robot`] here (or `Task`, `Backend`).
//!
//! The code runs inside the host process, behind `catch_unwind`: a panic is reported with
//! the plugin's name and the call, and the instance is refused from then on.

use fulcrum_plugin_api::prelude::*;

/// one-joint linear stage along a fixed axis (template)
#[plugin(robot, init = joint)]
pub struct LinearStage {
    /// direction of travel in the base frame (normalised)
    #[param(default = [1.0, 0.0, 0.0])]
    axis: Direction,
    /// half stroke: limits ±travel
    #[param(unit = "m", default = 0.1, positive)]
    travel: f64,
    /// speed limit
    #[param(unit = "m/s", default = 0.01, positive)]
    max_speed: f64,
    #[state]
    joints: Vec<Coord>,
}

impl LinearStage {
    /// The one joint `s`, with the limits the parameters give.
    fn joint(&mut self) -> Result<(), PluginError> {
        self.joints = vec![Coord::new("s", Motion::Linear)
            .limits(-self.travel, self.travel)
            .max_speed(self.max_speed)];
        Ok(())
    }
}

impl Robot for LinearStage {
    fn joints(&self) -> &[Coord] {
        &self.joints
    }
    fn actuators(&self) -> &[Coord] {
        // The joint is its own actuator.
        &self.joints
    }
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {
        let mut pose = Pose::IDENTITY;
        pose.translation = scale(&self.axis, q[0]);
        out.set_pose(&pose);
        // Twist [v; ω] of the tool in the base frame per unit joint rate.
        for (r, v) in self.axis.iter().enumerate() {
            out.jacobian.set(r, 0, *v);
        }
        out.actuators[0] = q[0];
        out.actuator_jacobian.set(0, 0, 1.0);
        Ok(())
    }
}
