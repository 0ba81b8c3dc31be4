//! Helpers shared by the integration tests: paths, a small PRNG, evaluation into owned
//! buffers, and pose/rotation utilities for finite differences.
#![allow(dead_code)]

use std::path::PathBuf;

use fulcrum_robot_urdf::{FrameOut, UrdfChain};

/// tests/urdf/ of the repository.
pub fn urdf_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/urdf")
}

/// xorshift64*: deterministic, no dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }
    pub fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// A state drawn uniformly within the joint limits (±π for unbounded joints).
pub fn random_state(chain: &UrdfChain, rng: &mut Rng) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| {
            let lo = if j.lower.is_finite() {
                j.lower
            } else {
                -std::f64::consts::PI
            };
            let hi = if j.upper.is_finite() {
                j.upper
            } else {
                std::f64::consts::PI
            };
            rng.uniform(lo, hi)
        })
        .collect()
}

/// A pose (column-major 4×4) and a 6×n Jacobian (column-major).
#[derive(Clone, Debug)]
pub struct Out {
    pub pose: [f64; 16],
    pub jac: Vec<f64>,
}

impl Out {
    pub fn position(&self) -> [f64; 3] {
        [self.pose[12], self.pose[13], self.pose[14]]
    }
    /// R[i][j], row i, column j.
    pub fn r(&self, i: usize, j: usize) -> f64 {
        self.pose[4 * j + i]
    }
    pub fn rotation(&self) -> [[f64; 3]; 3] {
        let mut r = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                r[i][j] = self.r(i, j);
            }
        }
        r
    }
    /// J[row][col].
    pub fn j(&self, row: usize, col: usize) -> f64 {
        self.jac[6 * col + row]
    }
}

/// Evaluates the tool and the given frames (buffers pre-filled with a sentinel so that a
/// buffer element left unwritten shows).
pub fn eval(chain: &UrdfChain, q: &[f64], frame_indices: &[usize]) -> (Out, Vec<Out>) {
    let n = chain.joints().len();
    let sentinel = 12345.678;
    let mut tool = Out {
        pose: [sentinel; 16],
        jac: vec![sentinel; 6 * n],
    };
    let mut outs: Vec<Out> = frame_indices
        .iter()
        .map(|_| Out {
            pose: [sentinel; 16],
            jac: vec![sentinel; 6 * n],
        })
        .collect();
    {
        let mut req: Vec<FrameOut<'_>> = outs
            .iter_mut()
            .zip(frame_indices)
            .map(|(o, &index)| FrameOut {
                index,
                pose: &mut o.pose,
                jacobian: &mut o.jac,
            })
            .collect();
        chain.evaluate(q, &mut tool.pose, &mut tool.jac, &mut req);
    }
    (tool, outs)
}

pub fn all_frames(chain: &UrdfChain) -> Vec<usize> {
    (0..chain.frames().len()).collect()
}

pub fn mat_mul_t(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    // a · bᵀ
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[j][k]).sum();
        }
    }
    r
}

/// The rotation vector of R (log map), valid away from a half turn.
pub fn log_so3(r: &[[f64; 3]; 3]) -> [f64; 3] {
    let v = [
        (r[2][1] - r[1][2]) / 2.0,
        (r[0][2] - r[2][0]) / 2.0,
        (r[1][0] - r[0][1]) / 2.0,
    ];
    let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let c = (r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0;
    let theta = s.atan2(c);
    let k = if s < 1e-300 { 1.0 } else { theta / s };
    [v[0] * k, v[1] * k, v[2] * k]
}

/// The twist [v; ω] (base axes) of a pose moving from `minus` to `plus` over `dt`.
pub fn fd_twist(plus: &Out, minus: &Out, dt: f64) -> [f64; 6] {
    let (pp, pm) = (plus.position(), minus.position());
    let w = log_so3(&mat_mul_t(&plus.rotation(), &minus.rotation()));
    [
        (pp[0] - pm[0]) / dt,
        (pp[1] - pm[1]) / dt,
        (pp[2] - pm[2]) / dt,
        w[0] / dt,
        w[1] / dt,
        w[2] / dt,
    ]
}

/// Worst |J − J_fd| over the Jacobian, relative to max(|J|max, 1e-3), for the tool and
/// every frame, by central differences of step h on each state joint.
pub fn worst_fd_error(chain: &UrdfChain, q: &[f64], h: f64) -> f64 {
    let frames = all_frames(chain);
    let (tool, outs) = eval(chain, q, &frames);
    let mut worst: f64 = 0.0;
    let targets: Vec<&Out> = std::iter::once(&tool).chain(outs.iter()).collect();
    let mut scale = vec![1e-3f64; targets.len()];
    for (t, s) in targets.iter().zip(scale.iter_mut()) {
        for x in &t.jac {
            *s = s.max(x.abs());
        }
    }
    for col in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[col] += h;
        qm[col] -= h;
        let (tp, op) = eval(chain, &qp, &frames);
        let (tm, om) = eval(chain, &qm, &frames);
        let plus: Vec<&Out> = std::iter::once(&tp).chain(op.iter()).collect();
        let minus: Vec<&Out> = std::iter::once(&tm).chain(om.iter()).collect();
        for k in 0..targets.len() {
            let fd = fd_twist(plus[k], minus[k], 2.0 * h);
            for row in 0..6 {
                let e = (fd[row] - targets[k].j(row, col)).abs() / scale[k];
                worst = worst.max(e);
            }
        }
    }
    worst
}
