//! The multi-backbone snake-like unit (SLU) as a Fulcrum robot plugin: two joints
//! (`theta_l`, the bending angle at the end disk, and `delta`, the bending plane), eqs
//! (3)-(9) and (13) of Kapoor, Simaan & Taylor (ICAR 2005) as computed by
//! `fulcrum-continuum`.
//!
//! The Jacobian maps `ψ̇ = (θ̇L, δ̇)` to the twist `[v; ω]` of the end disk {g} relative
//! to the base disk {b}, in {b}. The actuator map is the k secondary-backbone lengths L_i
//! (eq 3) with J_lψ (eq 13), so that speed limits can be stated on the backbones. It
//! publishes `backbone_0` … `backbone_K`, points of the central backbone
//! (`backbone_points = K`), so that a task can hold the unit's middle, not only its tip.

use fulcrum_continuum::Segment;
use fulcrum_plugin_api::prelude::*;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// multi-backbone continuum snake-like unit, constant curvature (eqs 3-9, 13)
#[plugin(robot, init = build)]
pub struct Slu {
    /// primary backbone length L
    #[param(unit = "m", default = 0.045, positive)]
    length: f64,
    /// radius r of the circle the secondary backbones sit on
    #[param(unit = "m", default = 0.010, positive)]
    pitch_radius: f64,
    /// number k of secondary backbones
    #[param(default = 3, min = 3, max = 64)]
    backbones: usize,
    /// K: frames `backbone_0` … `backbone_K` at arc lengths 0, L/K, …, L of the central
    /// backbone (the last is the end disk, the tool)
    #[param(default = 4, min = 1, max = 64)]
    backbone_points: usize,
    /// Its geometry, from the first three parameters.
    #[state]
    pub segment: Segment,
    #[state]
    joints: Vec<Coord>,
    #[state]
    actuators: Vec<Coord>,
    #[state]
    frames: Vec<String>,
}

impl Slu {
    /// The geometry and the reference limits: θL ∈ [0°, 90°], δ ∈ ±360°, ψ̇ ≤ 5°/s,
    /// backbone speeds ≤ 1 mm/s.
    fn build(&mut self) -> Result<(), PluginError> {
        let segment = Segment {
            length: self.length,
            pitch_radius: self.pitch_radius,
            backbones: self.backbones,
        };
        let joints = vec![
            Coord::new("theta_l", Motion::Angular)
                .limits(0.0, 90.0 * DEG)
                .max_speed(5.0 * DEG),
            Coord::new("delta", Motion::Angular)
                .limits(-360.0 * DEG, 360.0 * DEG)
                .max_speed(5.0 * DEG),
        ];
        let actuators = (0..segment.backbones)
            .map(|i| Coord::new(format!("backbone{}", i + 1), Motion::Linear).max_speed(1e-3))
            .collect();
        (self.segment, self.joints, self.actuators) = (segment, joints, actuators);
        self.frames = (0..=self.backbone_points)
            .map(|k| format!("backbone_{k}"))
            .collect();
        Ok(())
    }
}

impl Robot for Slu {
    fn joints(&self) -> &[Coord] {
        &self.joints
    }
    fn actuators(&self) -> &[Coord] {
        &self.actuators
    }
    fn evaluate(&self, q: &[f64], out: &mut RobotOutput<'_>) -> Result<(), PluginError> {
        let (theta_l, delta) = (q[0], q[1]);
        let e = self.segment.evaluate(theta_l, delta);
        out.set_pose(&Pose {
            rotation: e.rotation,
            translation: e.position,
        });
        for (c, col) in e.jacobian.iter().enumerate() {
            out.jacobian.col_mut(c).copy_from_slice(col);
        }
        for i in 0..self.segment.backbones {
            out.actuators[i] = self.segment.backbone_length(i, theta_l, delta);
            let row = self.segment.backbone_jacobian(i, theta_l, delta);
            out.actuator_jacobian.set_row(i, &row);
        }
        let step = self.segment.length / self.backbone_points as f64;
        for a in 0..out.frames.len() {
            let k = out.frames.indices()[a];
            let e = self.segment.evaluate_at(k as f64 * step, theta_l, delta);
            let (pose, mut jac) = out.frames.get_mut(a);
            Pose {
                rotation: e.rotation,
                translation: e.position,
            }
            .write_column_major(pose);
            for (c, col) in e.jacobian.iter().enumerate() {
                jac.col_mut(c).copy_from_slice(col);
            }
        }
        Ok(())
    }
    fn frames(&self) -> &[String] {
        &self.frames
    }
}
