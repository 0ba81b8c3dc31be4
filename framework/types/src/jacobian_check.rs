//! A Jacobian against central finite differences of its pose, for any kinematics that maps
//! a state to frames' poses and Jacobians: the composed chain (`fulcrum kinematics
//! --check`, through `fulcrum-core`) and one robot plugin in its own base frame (the test
//! `fulcrum new robot` writes, through `fulcrum-plugin-api`). One algorithm for both.
//!
//! Column j of the reference is `(p(q + h e_j) − p(q − h e_j)) / 2h` for v and
//! `vee(skew(R(q + h e_j) R(q − h e_j)ᵀ)) / 2h` for ω (the angular velocity in the frame
//! the poses are given in), h = [`STEP`] (m or rad): truncation O(h²) ≈ 1e-12, rounding
//! ≈ 1e-10. (Not the rotation's angle from the acos of its trace, which at θ = 2h loses
//! half the digits: 7e-5 of error on the LARS.) The error of a frame is the largest entry
//! of |J − J_fd| over the states, divided by its largest |J| entry (at least 1): a
//! relative figure, comparable between a 1 m arm and a 45 mm snake.

/// The step of the central differences (m or rad).
pub const STEP: f64 = 1e-6;

/// What a kinematics gives at one state: per frame its pose (column-major 4×4) and its
/// Jacobian (6 × n, column-major, `[v; ω]`, v of the frame's origin).
pub trait Kinematics {
    /// Number of frames.
    fn frames(&self) -> usize;
    /// Evaluates at `q`; `pose(f)` and `jacobian(f)` then read frame `f`.
    fn evaluate(&mut self, q: &[f64]) -> Result<(), String>;
    /// Pose of frame `f` after [`Kinematics::evaluate`].
    fn pose(&self, f: usize) -> [f64; 16];
    /// Jacobian entry (row `r`, column `c`) of frame `f`.
    fn jacobian(&self, f: usize, r: usize, c: usize) -> f64;
}

/// The verdict on one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameCheck {
    /// Largest |J − J_fd| over the states, relative (see the module); NaN when the
    /// Jacobian or the pose had a NaN.
    pub error: f64,
    /// Index of the state where it was largest.
    pub worst_state: usize,
    /// Row (0-5, `[v; ω]`) and joint (column) of the worst entry.
    pub worst_entry: (usize, usize),
}

/// Checks every frame of `k` at each state of `states` (each `n` long).
pub fn check(k: &mut impl Kinematics, states: &[Vec<f64>]) -> Result<Vec<FrameCheck>, String> {
    let nf = k.frames();
    let mut checks = vec![
        FrameCheck {
            error: 0.0,
            worst_state: 0,
            worst_entry: (0, 0),
        };
        nf
    ];
    for (si, q) in states.iter().enumerate() {
        let n = q.len();
        k.evaluate(q)?;
        let analytic: Vec<Vec<f64>> = (0..nf)
            .map(|f| (0..n * 6).map(|i| k.jacobian(f, i % 6, i / 6)).collect())
            .collect();
        let mut fd = vec![vec![0.0; 6 * n]; nf];
        let mut qh = q.clone();
        for j in 0..n {
            qh[j] = q[j] + STEP;
            k.evaluate(&qh)?;
            let plus: Vec<[f64; 16]> = (0..nf).map(|f| k.pose(f)).collect();
            qh[j] = q[j] - STEP;
            k.evaluate(&qh)?;
            for (f, p) in plus.iter().enumerate() {
                let col = difference(p, &k.pose(f));
                fd[f][6 * j..6 * j + 6].copy_from_slice(&col);
            }
            qh[j] = q[j];
        }
        for f in 0..nf {
            let scale = analytic[f].iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (i, (a, d)) in analytic[f].iter().zip(&fd[f]).enumerate() {
                let e = (a - d).abs() / scale;
                let c = &mut checks[f];
                // NaN (a frame left unwritten) counts as the worst, and stays.
                if e > c.error || (e.is_nan() && !c.error.is_nan()) {
                    *c = FrameCheck {
                        error: e,
                        worst_state: si,
                        worst_entry: (i % 6, i / 6),
                    };
                }
            }
        }
    }
    if let Some(q) = states.first() {
        k.evaluate(q)?;
    }
    Ok(checks)
}

/// `[v; ω]` from the poses at q + h and q − h (column-major 4×4).
fn difference(p: &[f64; 16], m: &[f64; 16]) -> [f64; 6] {
    let h2 = 2.0 * STEP;
    // R₊R₋ᵀ, element (r, c) = Σ_k R₊[r][k] R₋[c][k]; column-major: R[r][k] = m[4k + r].
    let d = |r: usize, c: usize| (0..3).map(|k| p[4 * k + r] * m[4 * k + c]).sum::<f64>();
    [
        (p[12] - m[12]) / h2,
        (p[13] - m[13]) / h2,
        (p[14] - m[14]) / h2,
        (d(2, 1) - d(1, 2)) / (2.0 * h2),
        (d(0, 2) - d(2, 0)) / (2.0 * h2),
        (d(1, 0) - d(0, 1)) / (2.0 * h2),
    ]
}

/// `count` states drawn uniformly within the joints' limits (a joint without a limit, or
/// with one beyond ±π rad or ±1 m, is drawn within ±π rad or ±1 m of 0, or within its own
/// limits when those lie outside that span), from `seed`: the same states on every machine.
pub fn random_states(joints: &[crate::Coord], count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut s = seed.max(1);
    let mut next = move || {
        // xorshift64*: enough to spread states; reproducible without a dependency.
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        (s.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|_| {
            joints
                .iter()
                .map(|j| {
                    let span = match j.motion {
                        crate::Motion::Angular => core::f64::consts::PI,
                        crate::Motion::Linear => 1.0,
                    };
                    let (lo, hi) = (j.lower.max(-span), j.upper.min(span));
                    let (lo, hi) = match (lo < hi, j.upper.is_finite()) {
                        (true, _) => (lo, hi),
                        (false, true) => (j.lower, j.upper),
                        (false, false) => (j.lower, j.lower),
                    };
                    lo + (hi - lo) * next()
                })
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planar two-link arm (unit links) with its exact Jacobian, and the same with
    /// the second column doubled.
    struct TwoLink {
        q: [f64; 2],
        wrong: bool,
    }

    impl Kinematics for TwoLink {
        fn frames(&self) -> usize {
            1
        }
        fn evaluate(&mut self, q: &[f64]) -> Result<(), String> {
            self.q = [q[0], q[1]];
            Ok(())
        }
        fn pose(&self, _f: usize) -> [f64; 16] {
            let (a, b) = (self.q[0], self.q[0] + self.q[1]);
            let mut m = [0.0; 16];
            m[0] = b.cos();
            m[1] = b.sin();
            m[4] = -b.sin();
            m[5] = b.cos();
            m[10] = 1.0;
            m[15] = 1.0;
            m[12] = a.cos() + b.cos();
            m[13] = a.sin() + b.sin();
            m
        }
        fn jacobian(&self, _f: usize, r: usize, c: usize) -> f64 {
            let (a, b) = (self.q[0], self.q[0] + self.q[1]);
            let col = match c {
                0 => [-a.sin() - b.sin(), a.cos() + b.cos(), 0.0, 0.0, 0.0, 1.0],
                _ => [-b.sin(), b.cos(), 0.0, 0.0, 0.0, 1.0],
            };
            col[r] * if self.wrong && c == 1 { 2.0 } else { 1.0 }
        }
    }

    #[test]
    fn a_right_jacobian_passes_and_a_wrong_one_is_caught() {
        let joints = [
            crate::Coord::new("a", crate::Motion::Angular).limits(-3.0, 3.0),
            crate::Coord::new("b", crate::Motion::Angular),
        ];
        let states = random_states(&joints, 20, 7);
        let mut right = TwoLink {
            q: [0.0; 2],
            wrong: false,
        };
        let e = check(&mut right, &states).unwrap()[0].error;
        assert!(e < 1e-9, "{e:e}");
        let mut wrong = TwoLink {
            q: [0.0; 2],
            wrong: true,
        };
        let c = &check(&mut wrong, &states).unwrap()[0];
        assert!(c.error > 0.1, "{c:?}");
        assert_eq!(c.worst_entry.1, 1);
    }
}
