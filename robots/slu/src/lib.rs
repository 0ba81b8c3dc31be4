//! The multi-backbone snake-like unit (SLU) as a Fulcrum robot plugin: two joints
//! (`theta_l`, the bending angle at the end disk, and `delta`, the bending plane), eqs
//! (3)-(9) and (13) of Kapoor, Simaan & Taylor (ICAR 2005) as computed by
//! `fulcrum-continuum`.
//!
//! The Jacobian maps `ψ̇ = (θ̇L, δ̇)` to the twist `[v; ω]` of the end disk {g} relative
//! to the base disk {b}, in {b}. The actuator map is the k secondary-backbone lengths L_i
//! (eq 3) with J_lψ (eq 13), so that speed limits can be stated on the backbones.

use fulcrum_continuum::Segment;
use fulcrum_plugin_api::{
    export_robot, Coord, Dimension, Motion, ParamDecl, Params, Plugin, PluginError, Pose, Robot,
    RobotOutput,
};

const DEG: f64 = core::f64::consts::PI / 180.0;

/// An SLU segment.
pub struct Slu {
    /// Its geometry.
    pub segment: Segment,
    joints: Vec<Coord>,
    actuators: Vec<Coord>,
}

impl Slu {
    /// An SLU of the given geometry with the reference limits: θL ∈ [0°, 90°], δ ∈ ±360°,
    /// ψ̇ ≤ 5°/s, backbone speeds ≤ 1 mm/s.
    pub fn new(segment: Segment) -> Self {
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
        Slu {
            segment,
            joints,
            actuators,
        }
    }
}

impl Plugin for Slu {
    const NAME: &'static str = "slu";
    const DESCRIPTION: &'static str =
        "multi-backbone continuum snake-like unit, constant curvature (eqs 3-9, 13)";
    const PARAMS: &'static [ParamDecl] = &[
        ParamDecl::number(
            "length",
            Dimension::LENGTH,
            0.045,
            "primary backbone length L",
        )
        .positive(),
        ParamDecl::number(
            "pitch_radius",
            Dimension::LENGTH,
            0.010,
            "radius r of the circle the secondary backbones sit on",
        )
        .positive(),
        ParamDecl::integer("backbones", 3, "number k of secondary backbones")
            .min(3.0)
            .max(64.0),
    ];

    fn create(params: &Params<'_>) -> Result<Self, PluginError> {
        Ok(Slu::new(Segment {
            length: params.number("length")?,
            pitch_radius: params.number("pitch_radius")?,
            backbones: params.integer("backbones")? as usize,
        }))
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
        Ok(())
    }
}

export_robot!(Slu);
