//! A straight tool through a port (a remote centre of motion held by the controller, not by
//! a mechanism) as a Fulcrum task plugin: the line through two frames of the tool, `from`
//! and `to` (its shaft), must pass within `radius` of a fixed world `point` (the trocar,
//! the throat's entry).
//!
//! Each tick, with a and b the two frames' origins, u = (b − a)/‖b − a‖ the shaft's
//! direction and λ = (c − a)·(b − a)/‖b − a‖² the place on the shaft closest to the port
//! centre c, the shaft point there is x = a + λ(b − a), its error e = x − c (⟂ u) and its
//! Jacobian J_x = (1 − λ)J_a + λJ_b (linear rows; λ held for the tick: e ⟂ u makes the
//! distance's derivative in λ zero, so holding it is exact to first order). Only the
//! error across the shaft counts (the tool may slide along it): with n₁, n₂ a basis of the
//! plane ⟂ u, the next tick's error `e + P J_x ṡ ΔT` must stay in the disc of `radius`:
//!
//! - `shape = "facets"`: `facets` half-planes whose polygon is inscribed in the disc, rows
//!   `−n_kᵀ J_x ṡ ≥ (n_k·e − r cos(π/n))/ΔT`. The polygon lies inside the circle, so
//!   obeying it keeps the shaft within `radius` (conservative by 1 − cos(π/n) of it: 1.9 %
//!   at 16 facets). (The suture sphere's facets of the paper circumscribe their sphere;
//!   here the port is tissue, so the safe side is taken.)
//! - `shape = "cone"`: one second-order cone of dimension 3,
//!   `(r/ΔT, [n₁ n₂]ᵀ (e/ΔT + J_x ṡ)) ∈ SOC`: the disc itself.
//!
//! The linearization errs by the shaft's turn over one tick (second order in ΔT): the
//! disc is shrunk by a margin, twice the last tick's measured error (how far the shaft
//! point across the shaft landed from where the previous tick's linear model put it), so
//! that the distance stays within `radius` itself, not within `radius` plus that error
//! (5e-8 m of overshoot on the Panda scene without it). The first tick has no error
//! measured yet: `margin` is kept on every tick for it (the Panda scene opens with a
//! 0.4 m/s approach whose first tick lands 15 µm past where its linear model said, so it
//! keeps 20 µm).
//!
//! Outputs: `distance` (m), the distance from c to the shaft's line at the tick, ‖e‖;
//! `lambda`, where along the shaft the port sits (0 at `from`, 1 at `to`); and
//! `linearization_error` (m), the error the margin is made of (0 on the first tick).
//!
//! It does not keep the port between the two frames (λ may leave [0, 1]: the line, not
//! the segment, is constrained, as a shaft longer than its two frames would be), does not
//! model the shaft's radius (subtract it from `radius`) and does not decide feasibility: a
//! start state with the shaft far outside the port is pulled back as fast as the other
//! limits allow, or the problem is infeasible.

use fulcrum_plugin_api::geom::{self, Vec3};
use fulcrum_plugin_api::prelude::*;

/// Upper bound on the facet count, so that a typo cannot ask for millions of rows (the
/// inscribed 360-gon is within 0.004 % of the circle).
const MAX_FACETS: usize = 360;

/// Closer than this (m), the two frames do not define a line.
const MIN_SHAFT: f64 = 1e-9;

/// How the port's disc is represented.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Choice)]
pub enum Shape {
    /// `facets` half-planes, inscribed.
    Facets,
    /// One second-order cone (clarabel).
    Cone,
}

/// a straight tool's shaft (the line from `from` to `to`) passes within `radius` of a fixed point
#[plugin(task)]
pub struct Port {
    /// frame at one end of the shaft (e.g. where the tool leaves the arm)
    #[param(default = "gripper")]
    from: Frame,
    /// frame at the other end (e.g. the tool's tip)
    #[param(default = "gripper")]
    to: Frame,
    /// the port's centre, in the world frame
    #[param(unit = "m", default = [0.0; 3])]
    point: Vec3,
    /// how far from `point` the shaft's line may pass
    #[param(unit = "m", default = 0.5e-3, positive)]
    radius: f64,
    /// kept from `radius` on every tick, besides the measured linearization error: what
    /// the first tick (with no error measured yet) may need when a run opens fast
    #[param(unit = "m", default = 0.0, min = 0.0)]
    margin: f64,
    /// the disc as inscribed facets or one exact cone
    #[param(default = "facets")]
    shape: Shape,
    /// number of facets
    #[param(default = 16, min = 3, max = MAX_FACETS)]
    facets: usize,
    /// (cos θ_k, sin θ_k) of the facets' directions in the plane ⟂ the shaft.
    #[state]
    directions: Vec<[f64; 2]>,
    /// The facets' normals this tick (world), kept to allocate nothing per tick.
    #[state]
    normals: Vec<Vec3>,
    /// Previous tick: λ, the shaft point, its linear Jacobian (3 × dof, column-major), the
    /// state, and the shaft's direction.
    #[state]
    prev_lambda: f64,
    #[state]
    prev_x: Vec3,
    #[state]
    prev_jx: Vec<f64>,
    #[state]
    prev_q: Vec<f64>,
    #[state]
    prev_u: Vec3,
}

/// The shaft at one tick: its error e across the shaft, the basis (n₁, n₂) of the plane ⟂
/// the shaft, and λ.
struct Shaft {
    error: Vec3,
    n1: Vec3,
    n2: Vec3,
    u: Vec3,
    lambda: f64,
}

impl Port {
    fn shaft(&self, a: Vec3, b: Vec3) -> Result<Shaft, PluginError> {
        let ab = geom::sub(&b, &a);
        let len2 = geom::dot(&ab, &ab);
        if len2.sqrt() < MIN_SHAFT {
            return Err(PluginError::new(format!(
                "the shaft's frames coincide ({:.3e} m apart): `from` and `to` must be two \
                 points of the tool's axis",
                len2.sqrt()
            )));
        }
        let lambda = geom::dot(&geom::sub(&self.point, &a), &ab) / len2;
        let x = geom::add(&a, &geom::scale(&ab, lambda));
        let u = geom::scale(&ab, 1.0 / len2.sqrt());
        // Any unit vector not along u starts the basis; the axis least along u is the best
        // conditioned.
        let pick = if u[0].abs() <= u[1].abs() && u[0].abs() <= u[2].abs() {
            [1.0, 0.0, 0.0]
        } else if u[1].abs() <= u[2].abs() {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        let n1 = geom::cross(&u, &pick);
        let n1 = geom::scale(&n1, 1.0 / geom::norm(&n1));
        let n2 = geom::cross(&u, &n1);
        Ok(Shaft {
            error: geom::sub(&x, &self.point),
            n1,
            n2,
            u,
            lambda,
        })
    }

    /// How far, across the shaft, the point at the previous tick's λ landed from where the
    /// previous tick's linear model put it.
    fn linearization_error(&self, a: Vec3, b: Vec3, q: &[f64]) -> f64 {
        let l = self.prev_lambda;
        let x = geom::add(&geom::scale(&a, 1.0 - l), &geom::scale(&b, l));
        let mut predicted = self.prev_x;
        for (c, (qc, pc)) in q.iter().zip(&self.prev_q).enumerate() {
            for (r, p) in predicted.iter_mut().enumerate() {
                *p += self.prev_jx[3 * c + r] * (qc - pc);
            }
        }
        let d = geom::sub(&x, &predicted);
        let along = geom::dot(&d, &self.prev_u);
        geom::norm(&geom::sub(&d, &geom::scale(&self.prev_u, along)))
    }
}

impl Task for Port {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        self.prev_jx = vec![0.0; 3 * chain.dof()];
        self.prev_q = vec![0.0; chain.dof()];
        let n = self.facets;
        self.directions = (0..n)
            .map(|k| {
                let t = k as f64 * core::f64::consts::TAU / n as f64;
                [t.cos(), t.sin()]
            })
            .collect();
        self.normals = vec![[0.0; 3]; n];
        Ok(TaskShape {
            objective_rows: 0,
            inequality_rows: match self.shape {
                Shape::Facets => n,
                Shape::Cone => 0,
            },
            cone_dims: match self.shape {
                Shape::Facets => vec![],
                Shape::Cone => vec![3],
            },
            bounds: false,
            outputs: vec![
                "distance".into(),
                "lambda".into(),
                "linearization_error".into(),
            ],
        })
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let (dof, dt) = (tick.dof(), tick.dt());
        let (a, b) = (
            tick.pose(self.from).translation,
            tick.pose(self.to).translation,
        );
        let s = self.shaft(a, b)?;
        let lin = if tick.tick() > 0 {
            self.linearization_error(a, b, tick.q())
        } else {
            0.0
        };
        // The disc the next tick must land in, shrunk by the linearization's error.
        let radius = (self.radius - self.margin - 2.0 * lin).max(0.0);
        let (ja, jb) = (tick.jacobian(self.from), tick.jacobian(self.to));
        let l = s.lambda;
        // Linear Jacobian of the shaft point x, column c.
        let jx = |c: usize| -> Vec3 {
            let (a, b) = (ja.col(c), jb.col(c));
            [0, 1, 2].map(|r| (1.0 - l) * a[r] + l * b[r])
        };
        match self.shape {
            Shape::Facets => {
                let inner = radius * (core::f64::consts::PI / self.facets as f64).cos();
                for (n, [c, si]) in self.normals.iter_mut().zip(&self.directions) {
                    *n = geom::add(&geom::scale(&s.n1, *c), &geom::scale(&s.n2, *si));
                }
                for c in 0..dof {
                    let j = jx(c);
                    for (g, n) in rows.g.col_mut(c).iter_mut().zip(&self.normals) {
                        *g = -geom::dot(n, &j);
                    }
                }
                for (h, n) in rows.h.iter_mut().zip(&self.normals) {
                    *h = (geom::dot(n, &s.error) - inner) / dt;
                }
            }
            Shape::Cone => {
                rows.d[0] = radius / dt;
                rows.d[1] = geom::dot(&s.n1, &s.error) / dt;
                rows.d[2] = geom::dot(&s.n2, &s.error) / dt;
                for c in 0..dof {
                    let j = jx(c);
                    let col = rows.c.col_mut(c);
                    col[1] = geom::dot(&s.n1, &j);
                    col[2] = geom::dot(&s.n2, &j);
                }
            }
        }
        rows.outputs[0] = geom::norm(&s.error);
        rows.outputs[1] = l;
        rows.outputs[2] = lin;
        self.prev_lambda = l;
        self.prev_x = geom::add(&geom::scale(&a, 1.0 - l), &geom::scale(&b, l));
        self.prev_u = s.u;
        self.prev_q.copy_from_slice(tick.q());
        for c in 0..dof {
            self.prev_jx[3 * c..3 * c + 3].copy_from_slice(&jx(c));
        }
        Ok(())
    }
}
