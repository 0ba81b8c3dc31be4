//! RCM-sphere suturing (Kapoor, Simaan & Taylor, eqs 15-18) as a Fulcrum task plugin.
//!
//! Objective (6 rows, eq 15a): the twist of `frame` (the gripper, whose origin is the
//! suture centre) tracks `[0, 0, 0, ω_d ẑ]`, with ẑ the frame's z axis at the start (fixed
//! in the world): zero linear velocity of the suture centre, rotation at ω_d about the
//! suture axis. Row weights `weight_linear` (×3) and `weight_angular` (×3) are W_g.
//!
//! Constraint (eq 15b): the accumulated drift of the suture centre from its start point
//! stays within ε. Linearized each tick: with p the centre now, p₀ at the start and J_v its
//! linear Jacobian, `‖p + J_v ṡ ΔT − p₀‖ ≤ ε`, written either as the paper's n×m facets
//! (eqs 16-17, rows `−M_k J_v ṡ ≥ (M_k·(p − p₀) − ε)/ΔT`, `M_k` the unit vector of polar
//! angle ξ_j = jπ/m and azimuth η_i = 2πi/n, k = (i−1)m + (j−1)) or as one exact
//! second-order cone `(ε/ΔT, (p − p₀)/ΔT + J_v ṡ) ∈ SOC` (`sphere = "cone"`).
//!
//! The facet polytope contains the sphere, so its drift can reach about ε/cos(π/8) at a
//! vertex; the cone holds ε itself, plus the linearization error of one tick.
//!
//! Outputs: `drift` (m), and `linearization_error` (m): how far the centre ended up from
//! where the previous tick's linear model put it, `‖p − (p_prev + J_v,prev (q − q_prev))‖`
//! (0 on the first tick). Since the bound is re-imposed on the accumulated drift every
//! tick, the drift can exceed the bound by at most this error.

use fulcrum_plugin_api::geom::{self, Vec3};
use fulcrum_plugin_api::prelude::*;

/// Largest n and m of the facet polytope: 256 × 256 facets are 65,536 rows per tick, far
/// past any accuracy the sphere needs (32 × 32 already bounds it to 0.5 %), and a count
/// above it is refused at the scene's key instead of sizing the QP buffers by it (10⁹ facets
/// asked for a 192 GB allocation and aborted the process).
const MAX_FACETS_PER_AXIS: usize = 256;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// How the drift sphere is represented.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Choice)]
pub enum Sphere {
    /// n×m facets (eqs 16-17).
    Facets,
    /// One second-order cone.
    Cone,
}

/// rotate a suture about its centre at ω_d, centre kept within ε of its start (eqs 15-18)
#[plugin(task, init = facets)]
pub struct Suture {
    /// frame whose origin is the suture centre
    #[param(default = "gripper")]
    frame: Frame,
    /// ω_d about the start z axis
    #[param(unit = "rad/s", default = DEG)]
    omega: f64,
    /// ε: radius of the drift sphere
    #[param(unit = "m", default = 1e-7, positive)]
    epsilon: f64,
    /// drift bound as n×m facets or one exact cone
    #[param(default = "facets")]
    sphere: Sphere,
    /// n: facet azimuths η_i = 2πi/n
    #[param(name = "facets_n", default = 8, min = 3, max = MAX_FACETS_PER_AXIS)]
    n: usize,
    /// m: facet polar angles ξ_j = jπ/m
    #[param(name = "facets_m", default = 8, min = 1, max = MAX_FACETS_PER_AXIS)]
    m: usize,
    /// W_g on the linear-velocity rows (the paper's 10³ per mm/s)
    #[param(name = "weight_linear", unit = "s/m", default = 1e6, positive)]
    w_lin: f64,
    /// W_g on the angular-velocity rows (the paper's 10³ per rad/s)
    #[param(name = "weight_angular", unit = "s/rad", default = 1e3, positive)]
    w_ang: f64,
    /// Facet normals M_k (world), k = (i−1)m + (j−1).
    #[state]
    normals: Vec<Vec3>,
    /// The same normals by component (x, y, z), for the row loop to run on whole vectors.
    #[state]
    normals_xyz: [Vec<f64>; 3],
    #[state]
    p_start: Vec3,
    #[state]
    axis: Vec3,
    /// Previous tick: centre position, its linear Jacobian (3 × dof, column-major), state.
    #[state]
    prev_p: Vec3,
    #[state]
    prev_jv: Vec<f64>,
    #[state]
    prev_q: Vec<f64>,
}

impl Suture {
    /// The facet normals M_k from n and m (eq 16).
    fn facets(&mut self) -> Result<(), PluginError> {
        let (n, m) = (self.n, self.m);
        self.normals = Vec::with_capacity(n * m);
        for i in 1..=n {
            let eta = i as f64 * core::f64::consts::TAU / n as f64;
            for j in 1..=m {
                let xi = j as f64 * core::f64::consts::PI / m as f64;
                self.normals
                    .push([eta.cos() * xi.sin(), eta.sin() * xi.sin(), xi.cos()]);
            }
        }
        self.normals_xyz = [0, 1, 2].map(|i| self.normals.iter().map(|v| v[i]).collect());
        Ok(())
    }
}

impl Task for Suture {
    fn setup(&mut self, chain: &ChainView<'_>) -> Result<TaskShape, PluginError> {
        self.prev_jv = vec![0.0; 3 * chain.dof()];
        self.prev_q = vec![0.0; chain.dof()];
        Ok(TaskShape {
            objective_rows: 6,
            inequality_rows: match self.sphere {
                Sphere::Facets => self.n * self.m,
                Sphere::Cone => 0,
            },
            cone_dims: match self.sphere {
                Sphere::Facets => vec![],
                Sphere::Cone => vec![4],
            },
            bounds: false,
            outputs: vec!["drift".into(), "linearization_error".into()],
        })
    }

    fn start(&mut self, tick: &TickView<'_>) -> Result<(), PluginError> {
        let pose = tick.pose(self.frame);
        self.p_start = pose.translation;
        self.axis = pose.axis(2);
        Ok(())
    }

    fn update(&mut self, tick: &TickView<'_>, rows: &mut TaskRows<'_>) -> Result<(), PluginError> {
        let dof = tick.dof();
        let dt = tick.dt();
        let j = tick.jacobian(self.frame);
        let p = tick.pose(self.frame).translation;
        let drift = geom::sub(&p, &self.p_start);
        // Objective: J ṡ ≈ [0; ω_d ẑ_start]. The matrices are walked column by column
        // (each a contiguous slice, one range check per column): element access through
        // `get`/`set` was a third of the whole tick.
        for c in 0..dof {
            rows.a.col_mut(c).copy_from_slice(j.col(c));
        }
        for r in 0..6 {
            rows.w[r] = if r < 3 { self.w_lin } else { self.w_ang };
            rows.b[r] = if r < 3 {
                0.0
            } else {
                self.omega * self.axis[r - 3]
            };
        }
        match self.sphere {
            Sphere::Facets => {
                let [nx, ny, nz] = &self.normals_xyz;
                for c in 0..dof {
                    let jc = j.col(c);
                    let (j0, j1, j2) = (jc[0], jc[1], jc[2]);
                    let gc = rows.g.col_mut(c);
                    for (g, ((x, y), z)) in gc.iter_mut().zip(nx.iter().zip(ny).zip(nz)) {
                        *g = -(x * j0 + y * j1 + z * j2);
                    }
                }
                for (h, mk) in rows.h.iter_mut().zip(&self.normals) {
                    *h = (geom::dot(mk, &drift) - self.epsilon) / dt;
                }
            }
            Sphere::Cone => {
                rows.d[0] = self.epsilon / dt;
                for c in 0..dof {
                    rows.c.col_mut(c)[1..4].copy_from_slice(&j.col(c)[..3]);
                }
                for r in 0..3 {
                    rows.d[r + 1] = drift[r] / dt;
                }
            }
        }
        rows.outputs[0] = geom::norm(&drift);
        // Where the previous tick's linear model said the centre would be.
        let q = tick.q();
        if tick.tick() > 0 {
            let mut predicted = self.prev_p;
            for c in 0..dof {
                let dq = q[c] - self.prev_q[c];
                for (r, pr) in predicted.iter_mut().enumerate() {
                    *pr += self.prev_jv[3 * c + r] * dq;
                }
            }
            rows.outputs[1] = geom::norm(&geom::sub(&p, &predicted));
        }
        self.prev_p = p;
        self.prev_q.copy_from_slice(q);
        for c in 0..dof {
            self.prev_jv[3 * c..3 * c + 3].copy_from_slice(&j.col(c)[..3]);
        }
        Ok(())
    }
}
