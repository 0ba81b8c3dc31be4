//! Teleoperation as a Fulcrum task plugin: the driven frame's world-frame twist `[v; ω]`
//! (v of its origin) tracks the operator's command, six weighted objective rows
//! `J ṡ ≈ [s_v R v_op; s_ω R ω_op]`, where `R` turns the command's frame into the world
//! (identity for `world`, `R_world_frame` for `tool`, `R_world_camera` for `camera`) and
//! `s_v`, `s_ω` are the motion scaling of a surgical master (a 5 mm hand motion moving
//! the tool 1 mm is `scale_linear = 0.2`).
//!
//! The runtime checks the operator's input before the tick (docs/teleop.md): whatever is
//! not a fresh, finite command with the clutch closed and the deadman held arrives here
//! as a non-active state, and the rows then ask for zero twist: the driven frame holds,
//! and the lower priority levels go on in what freedom is left. The constraints of the
//! scene (joint limits, speed limits, fixtures, the suture sphere) bind whatever the
//! operator asks: the rows are objectives, never constraints.

use fulcrum_plugin_api::prelude::*;

/// track the operator's twist command (teleoperation), scaled, in its frame
#[plugin(task)]
pub struct Teleop {
    /// the frame the operator drives
    #[param(default = "gripper")]
    frame: Frame,
    /// the frame of commands given in "camera" coordinates (the operator's view)
    #[param(default = "world")]
    camera: Frame,
    /// motion scaling of the linear command (robot velocity per operator velocity)
    #[param(default = 1.0, min = 0.0)]
    scale_linear: f64,
    /// motion scaling of the angular command
    #[param(default = 1.0, min = 0.0)]
    scale_angular: f64,
    /// weight of the v rows
    #[param(unit = "s/m", default = 1e6, min = 0.0)]
    weight_linear: f64,
    /// weight of the ω rows
    #[param(unit = "s/rad", default = 1e3, min = 0.0)]
    weight_angular: f64,
}

/// `R v` for a column-major 4×4 pose's rotation.
fn rotate(pose: &Pose, v: &[f64]) -> [f64; 3] {
    let r = &pose.rotation;
    let mut out = [0.0; 3];
    for (i, o) in out.iter_mut().enumerate() {
        *o = r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2];
    }
    out
}

impl Task for Teleop {
    fn setup(&mut self, _chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        Ok(TaskShape::objectives(6).with_outputs(&["state", "v_desired", "w_desired"]))
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let input = tick.operator();
        let mut desired = [0.0; 6];
        if input.state == InputState::Active {
            let c = &input.command;
            let (v, w) = match c.frame {
                CommandFrame::World => (
                    [c.twist[0], c.twist[1], c.twist[2]],
                    [c.twist[3], c.twist[4], c.twist[5]],
                ),
                CommandFrame::Tool => {
                    let p = tick.pose(self.frame);
                    (rotate(&p, &c.twist[..3]), rotate(&p, &c.twist[3..]))
                }
                CommandFrame::Camera => {
                    let p = tick.pose(self.camera);
                    (rotate(&p, &c.twist[..3]), rotate(&p, &c.twist[3..]))
                }
            };
            for i in 0..3 {
                desired[i] = self.scale_linear * v[i];
                desired[i + 3] = self.scale_angular * w[i];
            }
        }
        let j = tick.jacobian(self.frame);
        for r in 0..6 {
            for c in 0..tick.dof() {
                rows.a.set(r, c, j.get(r, c));
            }
            rows.b[r] = desired[r];
            rows.w[r] = if r < 3 {
                self.weight_linear
            } else {
                self.weight_angular
            };
        }
        rows.outputs[0] = f64::from(input.state.code());
        rows.outputs[1] = norm(&[desired[0], desired[1], desired[2]]);
        rows.outputs[2] = norm(&[desired[3], desired[4], desired[5]]);
        Ok(())
    }
}
