//! The "equivalent bent rigid tool" of Fig. 6b of Kapoor, Simaan & Taylor (ICAR 2005) as a
//! Fulcrum robot plugin: the SLU frozen at one configuration `(theta_l, delta)`, i.e. a
//! fixed transform `T_base_tool` with no joints and no actuators.

use fulcrum_continuum::Segment;
use fulcrum_plugin_api::{
    export_robot, Coord, Dimension, ParamDecl, Params, Plugin, PluginError, Pose, Robot,
    RobotOutput,
};

/// A rigid tool shaped like an SLU at one configuration.
pub struct RigidTool {
    /// The fixed `T_base_tool`.
    pub pose: Pose,
}

impl Plugin for RigidTool {
    const NAME: &'static str = "rigid_tool";
    const DESCRIPTION: &'static str =
        "bent rigid tool: the SLU frozen at (theta_l, delta), 0 DoF (Fig. 6b)";
    const PARAMS: &'static [ParamDecl] = &[
        ParamDecl::number(
            "theta_l",
            Dimension::ANGLE,
            core::f64::consts::FRAC_PI_4,
            "frozen bending angle θL (π/2 is straight)",
        )
        .min(0.0)
        .max(core::f64::consts::PI),
        ParamDecl::number(
            "delta",
            Dimension::ANGLE,
            0.0,
            "frozen bending-plane angle δ",
        ),
        ParamDecl::number("length", Dimension::LENGTH, 0.045, "backbone length L").positive(),
        ParamDecl::number(
            "pitch_radius",
            Dimension::LENGTH,
            0.010,
            "pitch radius r of the SLU it copies (shape only)",
        )
        .positive(),
        ParamDecl::integer("backbones", 3, "backbones k of the SLU it copies")
            .min(3.0)
            .max(64.0),
    ];

    fn create(params: &Params<'_>) -> Result<Self, PluginError> {
        let segment = Segment {
            length: params.number("length")?,
            pitch_radius: params.number("pitch_radius")?,
            backbones: params.integer("backbones")? as usize,
        };
        let e = segment.evaluate(params.number("theta_l")?, params.number("delta")?);
        Ok(RigidTool {
            pose: Pose {
                rotation: e.rotation,
                translation: e.position,
            },
        })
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
        Ok(())
    }
}

export_robot!(RigidTool);
