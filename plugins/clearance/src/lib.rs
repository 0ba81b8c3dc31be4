//! Clearance between two bodies as a Fulcrum task plugin: two tools' shafts, two SLU
//! backbones, a tool and a fixed structure. Each body is a point, a segment or a polyline
//! through frames of the chain (`a = ["left.backbone_0", …, "left.backbone_4"]`), and the
//! task keeps their distance d at least `d_safe` with one inequality row, the vector-field
//! inequality of Marinho, Adorno, Cao & Dahroug (T-RO 2019), the form of mink's collision
//! limit: `ḋ ≥ −η (d − d_safe)/ΔT`, so that the bodies approach the safe distance by at most
//! the fraction η of the remaining gap per tick and a violation is pushed back.
//!
//! ḋ comes from [`geometry`]: the closest points of the two bodies, the unit normal between
//! them, and the weights that make ḋ = nᵀ (ṗ_a − ṗ_b) a combination of the frames' linear
//! Jacobians (the closest points held at their place on their segments: exact to first
//! order). One QP over every joint of the scene: both arms move to keep the clearance, the
//! answer is optimal for both tools together. A polyline body gets one row per pair of
//! pieces (segment against segment): each pair's distance is smooth where the body's
//! minimum is not (the closest pair switches), so no pair that is about to touch goes
//! without its row. A row is written only while its pair is nearer than `detect`; farther,
//! it is a row of zeros with a right-hand side far below zero (the QP's shape stays fixed,
//! the row never binds).
//!
//! The row is linear in the tick's motion, so the distance it lands on is off by the
//! bodies' turn over the tick (second order in ΔT): the task measures that error (the
//! distance reached against the previous row's prediction, `d_prev + g_prev (q − q_prev)`)
//! and keeps `(1 + 1/η)` times the last shortfall from the gap, so that d stays at
//! `d_safe` itself rather than `d_safe` minus that error (6.9e-8 m below it in
//! two_slu_throat without it). Why that factor: a row that closes the fraction η of the gap
//! `d − d_safe − k e` per tick and lands `e` short settles where `η (d − d_safe − k e) = −e`,
//! i.e. at `d_safe + (k − 1/η) e`: `k = 1/η` settles on `d_safe` exactly and any growth of
//! `e` from one tick to the next (an operator pressing harder) takes it below (2.3e-8 m in
//! two_slu_teleop_recorded with `k = 2`, η = 0.5); `k = 1 + 1/η` settles `e` above it, room
//! for `e` to double in a tick. (The port's disc, a gain of 1, keeps 2 e: the same rule.)
//!
//! The kept error is the last tick's: on the tick where it jumps (an operator's burst that
//! starts against the other body) d can land below `d_safe` by that tick's error before
//! it is measured (2.9e-7 m in the two-tool soak); `margin` is kept on every tick for it,
//! as the port's is.
//!
//! Outputs: `distance` (m), d at the tick; `linearization_error` (m), the last shortfall.
//! It does not model the bodies' radii (add them to `d_safe`).

pub mod geometry;

use fulcrum_plugin_api::prelude::*;
use geometry::{add_distance_row, closest, distance_rate_weights, Primitive, Side, Vec3};

/// Most frames of one body (a polyline of 63 segments).
const MAX_VERTICES: usize = 64;

/// The right-hand side of a row that must never bind (the bodies are farther than
/// `detect`): far below any rate of the distance.
const INACTIVE: f64 = -1e9;

/// keep two bodies (points, segments or polylines through frames) at least d_safe apart
#[plugin(task, init = sizes)]
pub struct Clearance {
    /// first body: one frame (a point), two (a segment) or more (a polyline through them)
    a: Vec<Frame>,
    /// second body, as `a`
    b: Vec<Frame>,
    /// the smallest distance allowed between them
    #[param(unit = "m", default = 1e-3, min = 0.0)]
    d_safe: f64,
    /// within this distance the row is written (beyond it, it is inactive)
    #[param(unit = "m", default = 0.02, positive)]
    detect: f64,
    /// η: fraction of the gap to d_safe the bodies may close per tick
    #[param(default = 0.5, positive, max = 1.0)]
    gain: f64,
    /// kept from the gap on every tick, besides the measured error: for the tick on
    /// which that error jumps (a burst that starts against the other body) before it is
    /// measured
    #[param(unit = "m", default = 0.0, min = 0.0)]
    margin: f64,
    /// Vertex positions this tick (world), kept to allocate nothing per tick.
    #[state]
    pa: Vec<Vec3>,
    #[state]
    pb: Vec<Vec3>,
    /// The previous tick's row (one entry per joint), state and distance, when written.
    #[state]
    prev_g: Vec<f64>,
    #[state]
    prev_q: Vec<f64>,
    #[state]
    prev_d: Vec<Option<f64>>,
}

impl Clearance {
    fn sizes(&mut self) -> Result<(), PluginError> {
        for (name, body) in [("a", &self.a), ("b", &self.b)] {
            if body.is_empty() || body.len() > MAX_VERTICES {
                return Err(PluginError::new(format!(
                    "`{name}` lists {} frames: a body is 1 (a point), 2 (a segment) or up to \
                     {MAX_VERTICES} (a polyline) frames",
                    body.len()
                )));
            }
        }
        self.pa = vec![[0.0; 3]; self.a.len()];
        self.pb = vec![[0.0; 3]; self.b.len()];
        Ok(())
    }
}

/// The pieces of a body: its point, its segment, or each segment of its polyline, with the
/// index of its first vertex.
fn piece(p: &[Vec3], k: usize) -> (Primitive<'static>, usize) {
    match p {
        [x] => (Primitive::Point(*x), 0),
        _ => (Primitive::Segment(p[k], p[k + 1]), k),
    }
}

/// How many pieces a body of `n` frames has.
fn pieces(n: usize) -> usize {
    n.saturating_sub(1).max(1)
}

impl Task for Clearance {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        let pairs = pieces(self.a.len()) * pieces(self.b.len());
        self.prev_g = vec![0.0; pairs * chain.dof()];
        self.prev_q = vec![0.0; chain.dof()];
        self.prev_d = vec![None; pairs];
        let mut shape = TaskShape::inequalities(pairs);
        shape.outputs = vec!["distance".into(), "linearization_error".into()];
        Ok(shape)
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        for (p, f) in self.pa.iter_mut().zip(&self.a) {
            *p = tick.pose(*f).translation;
        }
        for (p, f) in self.pb.iter_mut().zip(&self.b) {
            *p = tick.pose(*f).translation;
        }
        let (n, nb) = (tick.dof(), pieces(self.b.len()));
        let (mut nearest, mut worst_shortfall) = (f64::INFINITY, 0.0f64);
        for i in 0..pieces(self.a.len()) {
            for k in 0..nb {
                let r = i * nb + k;
                let (d, shortfall) = self.pair_row(tick, r, i, k, rows)?;
                nearest = nearest.min(d);
                worst_shortfall = worst_shortfall.max(shortfall);
            }
        }
        self.prev_q.copy_from_slice(&tick.q()[..n]);
        rows.outputs[0] = nearest;
        rows.outputs[1] = worst_shortfall;
        Ok(())
    }
}

impl Clearance {
    /// Row `r`: piece `i` of a against piece `k` of b. Returns their distance and how far
    /// short of the previous tick's prediction it fell.
    fn pair_row(
        &mut self,
        tick: &TickView<'_>,
        r: usize,
        i: usize,
        k: usize,
        rows: &mut TaskRows<'_>,
    ) -> Result<(f64, f64), PluginError> {
        let n = tick.dof();
        let ((a, va), (b, vb)) = (piece(&self.pa, i), piece(&self.pb, k));
        let c = closest(&a, &b);
        if !c.is_valid() {
            return Err(PluginError::new(format!(
                "the bodies' distance is not defined (a frame's position is not finite: {:?} / {:?})",
                self.pa, self.pb
            )));
        }
        let g_prev = &mut self.prev_g[r * n..(r + 1) * n];
        let shortfall = self.prev_d[r].map_or(0.0, |d_prev| {
            let moved: f64 = g_prev
                .iter()
                .zip(tick.q().iter().zip(&self.prev_q))
                .map(|(g, (q, p))| g * (q - p))
                .sum();
            (d_prev + moved - c.distance).max(0.0)
        });
        rows.h[r] = INACTIVE;
        self.prev_d[r] = None;
        if c.distance >= self.detect {
            return Ok((c.distance, shortfall));
        }
        let terms = distance_rate_weights(&a, &b, &c)
            .ok_or_else(|| PluginError::new("no distance rate for these bodies"))?;
        let (fa, fb) = (&self.a, &self.b);
        for (j, gj) in g_prev.iter_mut().enumerate() {
            let mut g = [0.0];
            add_distance_row(c.normal, &terms, &mut g, |side, vertex, _| {
                let f = match side {
                    Side::A => fa[va + vertex],
                    Side::B => fb[vb + vertex],
                };
                let col = tick.jacobian(f).col(j);
                [col[0], col[1], col[2]]
            });
            rows.g.set(r, j, g[0]);
            *gj = g[0];
        }
        let gap = c.distance - self.d_safe - self.margin - (1.0 + 1.0 / self.gain) * shortfall;
        rows.h[r] = -self.gain * gap / tick.dt();
        self.prev_d[r] = Some(c.distance);
        Ok((c.distance, shortfall))
    }
}
