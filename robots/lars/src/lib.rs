//! The LARS robot of Taylor et al. as a Fulcrum robot plugin: an X-Y-Z stage, two
//! rotations about a remote centre of motion (RCM) and a roll about the tool shaft.
//!
//! Forward kinematics is eq (1) of Kapoor, Simaan & Taylor (ICAR 2005), taken literally:
//! `T_base_tool = [I|d1 x][I|d2 y][I|d3 z] [R(y,θ4)|0][R(x,θ5)|0] [I|p_offset] [R(x,π)|0]
//! [R(z,θ6)|0]`, so `(d1, d2, d3)` is the RCM and the tool frame sits `p_offset` from it
//! (rotated by θ4, θ5). The Jacobian (eq 2) maps joint rates to the twist `[v; ω]` of the
//! tool frame in the base frame (v of the tool origin). Actuators are the joints
//! themselves (identity map). SI units: m, rad.

use fulcrum_plugin_api::geom::{self, Vec3};
use fulcrum_plugin_api::prelude::*;

/// LARS: X-Y-Z stage, two rotations about a remote centre of motion, tool roll (eq 1)
#[plugin(robot, init = reference_limits)]
pub struct Lars {
    /// tool-frame origin from the remote centre of motion, in the RCM frame (eq 1)
    #[param(unit = "m", default = [0.0, 0.0, -0.1])]
    pub p_offset: Vec3,
    #[state]
    joints: Vec<Coord>,
    #[state]
    frames: Vec<String>,
}

const DEG: f64 = core::f64::consts::PI / 180.0;

/// The frames it publishes: `stage`, the X-Y-Z stage's carriage (at the RCM, axes of the
/// base), and `rcm`, the RCM turned by θ4 and θ5 (its z axis along the tool shaft, the
/// shaft's line through the RCM and the tool origin).
const LINKS: [&str; 2] = ["stage", "rcm"];

impl Lars {
    /// A LARS with the given offset and the reference limits.
    pub fn new(p_offset: Vec3) -> Self {
        let mut lars = Lars {
            p_offset,
            joints: Vec::new(),
            frames: Vec::new(),
        };
        lars.set_reference_limits();
        lars
    }

    /// The joints with the reference limits (±250 mm, ±80°, ±360°).
    fn set_reference_limits(&mut self) {
        let lin = |n: &str| Coord::new(n, Motion::Linear).limits(-0.25, 0.25);
        let ang = |n: &str, lim: f64| Coord::new(n, Motion::Angular).limits(-lim, lim);
        self.joints = vec![
            lin("d1"),
            lin("d2"),
            lin("d3"),
            ang("theta4", 80.0 * DEG),
            ang("theta5", 80.0 * DEG),
            ang("theta6", 360.0 * DEG),
        ];
        self.frames = LINKS.iter().map(|s| s.to_string()).collect();
    }

    fn reference_limits(&mut self) -> Result<(), PluginError> {
        self.set_reference_limits();
        Ok(())
    }

    /// `T_base_tool` and the 6×6 Jacobian (columns `[v; ω]`) at `q`.
    pub fn kinematics(&self, q: &[f64]) -> (Pose, [[f64; 6]; 6]) {
        let d = [q[0], q[1], q[2]];
        let r4 = geom::rot_y(q[3]);
        let r45 = geom::mul(&r4, &geom::rot_x(q[4]));
        let rotation = geom::mul(
            &geom::mul(&r45, &geom::rot_x(core::f64::consts::PI)),
            &geom::rot_z(q[5]),
        );
        // Lever from the RCM to the tool origin.
        let lever = geom::mul_vec(&r45, &self.p_offset);
        let translation = geom::add(&d, &lever);
        let mut j = [[0.0; 6]; 6];
        for (i, col) in j.iter_mut().take(3).enumerate() {
            col[i] = 1.0;
        }
        // θ4 turns about the world y axis through the RCM; θ5 about the once-turned x axis.
        let a4 = [0.0, 1.0, 0.0];
        let a5 = geom::col(&r4, 0);
        // θ6 rolls about the tool's own z axis, through the tool origin: no lever.
        let a6 = geom::col(&rotation, 2);
        for (col, axis, lever) in [(3, a4, lever), (4, a5, lever), (5, a6, [0.0; 3])] {
            let v = geom::cross(&axis, &lever);
            j[col] = [v[0], v[1], v[2], axis[0], axis[1], axis[2]];
        }
        (
            Pose {
                rotation,
                translation,
            },
            j,
        )
    }
}

impl Lars {
    /// Pose and Jacobian of published frame `k` (`LINKS[k]`) at `q`: both sit at the
    /// RCM `(d1, d2, d3)`, moved by the stage alone; `rcm` also turns with θ4, θ5.
    fn link(&self, k: usize, q: &[f64], pose: &mut [f64], jac: &mut MatMut<'_>) {
        let r4 = geom::rot_y(q[3]);
        let rotation = if k == 0 {
            geom::IDENTITY
        } else {
            geom::mul(&r4, &geom::rot_x(q[4]))
        };
        Pose {
            rotation,
            translation: [q[0], q[1], q[2]],
        }
        .write_column_major(pose);
        for i in 0..3 {
            jac.set(i, i, 1.0);
        }
        if k == 1 {
            let a5 = geom::col(&r4, 0);
            jac.set(4, 3, 1.0);
            for (r, v) in a5.iter().enumerate() {
                jac.set(3 + r, 4, *v);
            }
        }
    }
}

impl Robot for Lars {
    fn joints(&self) -> &[Coord] {
        &self.joints
    }
    fn actuators(&self) -> &[Coord] {
        &self.joints
    }
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {
        let (pose, j) = self.kinematics(q);
        out.set_pose(&pose);
        for (c, col) in j.iter().enumerate() {
            out.jacobian.col_mut(c).copy_from_slice(col);
        }
        out.actuators.copy_from_slice(q);
        out.actuator_jacobian.fill(0.0);
        for i in 0..6 {
            out.actuator_jacobian.set(i, i, 1.0);
        }
        for a in 0..out.frames.len() {
            let k = out.frames.indices()[a];
            let (pose, mut jac) = out.frames.get_mut(a);
            self.link(k, q, pose, &mut jac);
        }
        Ok(())
    }
    fn frames(&self) -> &[String] {
        &self.frames
    }
}
