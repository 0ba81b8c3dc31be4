//! A frame's origin along a path in time, as a Fulcrum task plugin: a circle of `radius`
//! about the frame's start position, in the plane ⟂ `normal`, once every `period`.
//!
//! The desired point is `p_d(t) = p₀ + r (cos φ e₁ + sin φ e₂)`, φ = 2πt/T, with e₁ the
//! component of `start_direction` ⟂ `normal` (normalized) and e₂ = normal × e₁: at t = 0 the
//! point is r from the start, so the run opens with an approach of r, taken as fast as the
//! other constraints allow. Three weighted objective rows track the desired velocity with
//! a correction of the position error: `J_v ṡ ≈ ṗ_d(t + ΔT) + gain · (p_d(t + ΔT) − p − ṗ_d ΔT)/ΔT`,
//! which with gain = 1 asks the point to land on p_d one tick ahead (dead-beat) and with a
//! smaller gain closes the gap by that fraction per tick. Orientation is left to the other
//! tasks (a port, a posture).
//!
//! Outputs: `error` (m), ‖p_d(t) − p‖; `displacement` (m), ‖p − p₀‖, how far the point is
//! from where it started.

use fulcrum_plugin_api::geom::{self, Vec3};
use fulcrum_plugin_api::prelude::*;

/// the origin of a frame traces a circle about its start position
#[plugin(task, init = basis)]
pub struct Trajectory {
    /// the frame whose origin moves
    #[param(default = "gripper")]
    frame: Frame,
    /// radius of the circle
    #[param(unit = "m", default = 0.01, positive)]
    radius: f64,
    /// time for one turn
    #[param(unit = "s", default = 4.0, positive)]
    period: f64,
    /// normal of the circle's plane (world), turned about right-handed
    #[param(default = [0.0, 0.0, 1.0])]
    normal: Direction,
    /// direction (world) from the start to the circle's first point; its part along
    /// `normal` is dropped
    #[param(default = [1.0, 0.0, 0.0])]
    start_direction: Direction,
    /// fraction of the position error closed per tick (1: dead-beat)
    #[param(default = 0.5, positive, max = 1.0)]
    gain: f64,
    /// weight of the three rows
    #[param(unit = "s/m", default = 1e6, positive)]
    weight: f64,
    #[state]
    e1: Vec3,
    #[state]
    e2: Vec3,
    #[state]
    p_start: Vec3,
}

impl Trajectory {
    fn basis(&mut self) -> Result<(), PluginError> {
        let n = *self.normal;
        let d = *self.start_direction;
        let e1 = geom::sub(&d, &geom::scale(&n, geom::dot(&d, &n)));
        let len = geom::norm(&e1);
        if len < 1e-6 {
            return Err(PluginError::new(
                "`start_direction` is along `normal`: give a direction in the circle's plane",
            ));
        }
        self.e1 = geom::scale(&e1, 1.0 / len);
        self.e2 = geom::cross(&n, &self.e1);
        Ok(())
    }

    /// p_d(t) and ṗ_d(t).
    fn desired(&self, t: f64) -> (Vec3, Vec3) {
        let w = core::f64::consts::TAU / self.period;
        let (s, c) = (w * t).sin_cos();
        let r = self.radius;
        let p = geom::add(
            &self.p_start,
            &geom::add(&geom::scale(&self.e1, r * c), &geom::scale(&self.e2, r * s)),
        );
        let v = geom::add(
            &geom::scale(&self.e1, -r * w * s),
            &geom::scale(&self.e2, r * w * c),
        );
        (p, v)
    }
}

impl Task for Trajectory {
    fn setup(&mut self, _chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        let mut shape = TaskShape::objectives(3);
        shape.outputs = vec!["error".into(), "displacement".into()];
        Ok(shape)
    }

    fn start(&mut self, tick: &TickView<'_>) -> Result<(), PluginError> {
        self.p_start = tick.pose(self.frame).translation;
        Ok(())
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let (t, dt) = (tick.t(), tick.dt());
        let j = tick.jacobian(self.frame);
        let p = tick.pose(self.frame).translation;
        let (p_next, v_next) = self.desired(t + dt);
        // Where the desired velocity alone would leave the point, and the gap it leaves.
        let coast = geom::add(&p, &geom::scale(&v_next, dt));
        let gap = geom::sub(&p_next, &coast);
        for c in 0..tick.dof() {
            let col = j.col(c);
            for r in 0..3 {
                rows.a.set(r, c, col[r]);
            }
        }
        for r in 0..3 {
            rows.b[r] = v_next[r] + self.gain * gap[r] / dt;
            rows.w[r] = self.weight;
        }
        rows.outputs[0] = geom::norm(&geom::sub(&self.desired(t).0, &p));
        rows.outputs[1] = geom::norm(&geom::sub(&p, &self.p_start));
        Ok(())
    }
}
