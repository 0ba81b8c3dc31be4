//! The `urdf` robot plugin: [`UrdfChain`] behind the plugin ABI. Joints are the URDF's
//! (names, position and velocity limits, which `[robot.limits]` overrides as for every
//! robot), the actuators are the joints themselves, and every link of the chain is a
//! published frame (`arm.panda_link4`), evaluated only when a task names it.

use fulcrum_plugin_api::prelude::*;

use crate::model::{JointKind, TipOffset, UrdfChain};

/// a serial arm from a URDF file: the chain from link `base` to link `tip`
#[plugin(robot, name = "urdf", init = load)]
pub struct Urdf {
    /// the URDF file, relative to the scene's folder
    file: std::path::PathBuf,
    /// the chain's first link (its frame is the robot's base)
    base: String,
    /// the chain's last link (its frame, moved by the tip offset, is the tool)
    tip: String,
    /// tool-centre point from the tip link, in the tip link's frame
    #[param(unit = "m", default = [0.0; 3])]
    tip_translation: [f64; 3],
    /// roll, pitch, yaw of the tool frame in the tip link's frame (URDF `rpy`)
    #[param(unit = "rad", default = [0.0; 3])]
    tip_rpy: [f64; 3],
    #[state]
    chain: Option<UrdfChain>,
    #[state]
    joints: Vec<Coord>,
}

impl Urdf {
    fn load(&mut self) -> Result<(), PluginError> {
        let offset = TipOffset {
            translation: self.tip_translation,
            rpy: self.tip_rpy,
        };
        let chain = UrdfChain::load(&self.file, &self.base, &self.tip, Some(offset))
            .map_err(|e| PluginError::new(e.to_string()))?;
        self.joints = chain
            .joints()
            .iter()
            .map(|j| {
                let motion = match j.kind {
                    JointKind::Prismatic => Motion::Linear,
                    JointKind::Revolute | JointKind::Continuous => Motion::Angular,
                };
                Coord::new(j.name.clone(), motion)
                    .limits(j.lower, j.upper)
                    .max_speed(j.max_speed)
            })
            .collect();
        self.chain = Some(chain);
        Ok(())
    }
}

impl Robot for Urdf {
    fn joints(&self) -> &[Coord] {
        &self.joints
    }
    fn actuators(&self) -> &[Coord] {
        &self.joints
    }
    fn frames(&self) -> &[String] {
        self.chain.as_ref().map_or(&[], |c| c.frames())
    }
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {
        let chain = self
            .chain
            .as_ref()
            .ok_or_else(|| PluginError::new("no chain loaded"))?;
        let mut pose = [0.0; 16];
        let n = q.len();
        if out.jacobian.stride() != 6 {
            return Err(PluginError::new("the tool's Jacobian buffer is not 6 × n"));
        }
        let (indices, poses, jacobians) = out.frames.buffers();
        chain.evaluate_flat(
            q,
            &mut pose,
            out.jacobian.as_mut_slice(),
            indices,
            poses,
            jacobians,
        );
        out.pose.copy_from_slice(&pose);
        out.actuators.copy_from_slice(q);
        for i in 0..n {
            out.actuator_jacobian.set(i, i, 1.0);
        }
        Ok(())
    }
}
