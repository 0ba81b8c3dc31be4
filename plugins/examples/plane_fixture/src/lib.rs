//! A plane virtual fixture: the worked example of docs/writing-a-constraint-plugin.md.
use fulcrum_plugin_api::prelude::*;

/// Keeps a frame's origin on the side of a plane that its normal points to.
#[plugin(task)]
pub struct PlaneFixture {
    /// The frame whose origin is constrained.
    frame: Frame,
    /// A point of the plane, world frame.
    #[param(unit = "m")]
    origin: [f64; 3],
    /// Towards the allowed side, world frame (normalized; zero is refused).
    normal: Direction,
}

impl Task for PlaneFixture {
    fn setup(&mut self, _: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        Ok(TaskShape::inequalities(1))
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        // The signed distance d = n·(p − o) stays ≥ 0 after the tick: (n·J_v) ṡ ≥ −d/ΔT.
        let d = dot(&self.normal, &sub(&tick.position(self.frame), &self.origin));
        let j = tick.jacobian(self.frame);
        rows.g.set_row_with(0, |c| dot(&self.normal, &j.linear(c)));
        rows.h[0] = -d / tick.dt();
        Ok(())
    }
}
