//! Kinematics of a multi-backbone constant-curvature continuum segment: the snake-like unit
//! (SLU) of Kapoor, Simaan & Taylor (ICAR 2005), eqs (3)-(9) and (13), in the consistent
//! reading of `shared/docs/READING-THE-PAPER.md`.
//!
//! A plain library (no plugin export) so that the `slu` robot and the `rigid_tool` robot
//! (the SLU frozen at one configuration) share one implementation. SI units: m, rad.
//!
//! Frames: {b} is the base disk, {g} the gripper / end disk. The bending plane is turned by
//! `-δ` about z_b; within it the backbone tangent goes from `θ(0) = π/2` to `θ(L) = θL`,
//! so `θL = π/2` is straight. With `α = θL − π/2`:
//! - `p_b = R(z, −δ) · L · [(cos α − 1)/α, 0, sin α/α]` (eq 7, series near α = 0),
//! - `R_b_g = R(z, −δ) R(y, π/2 − θL) R(z, δ)` (eq 4),
//! - backbone `i` (0-based) sits at angle `i·2π/k` on the base disk at radius r, and its
//!   length is `L_i = L + r cos(δ + i·2π/k) α` (eq 3, corrected).
//!
//! Every formula is finite and smooth through `α = 0`: near it the quotients are evaluated
//! by their Taylor series (to rounding), far from it in closed forms without cancellation.

use fulcrum_plugin_api::geom::{self, Mat3, Vec3};

/// Geometry of one segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Length L of the primary (central) backbone, m.
    pub length: f64,
    /// Pitch radius r of the secondary backbones, m.
    pub pitch_radius: f64,
    /// Number k of secondary backbones (≥ 3).
    pub backbones: usize,
}

/// `(f, g, f', g')` with `f = (cos α − 1)/α`, `g = sin α / α` and their derivatives.
pub fn shape_functions(alpha: f64) -> (f64, f64, f64, f64) {
    if alpha.abs() < 0.5 {
        // Series: f = Σ_{k≥1} (−1)^k α^{2k−1}/(2k)!, g = Σ_{k≥0} (−1)^k α^{2k}/(2k+1)!.
        // Twelve terms reach rounding for |α| < 0.5 (the next term is < 1e-25).
        let a2 = alpha * alpha;
        let (mut f, mut g, mut fp, mut gp) = (0.0, 1.0, 0.0, 0.0);
        // term_even = α^{2k−2}/(2k)! · (−1)^k, built incrementally.
        let mut pow = 1.0; // α^{2k-2}
        let mut fact_even = 1.0; // (2k)!
        let mut sign = -1.0;
        for k in 1..=12 {
            let kk = k as f64;
            fact_even *= (2.0 * kk - 1.0) * (2.0 * kk);
            let fact_odd = fact_even * (2.0 * kk + 1.0); // (2k+1)!
                                                         // f term: (−1)^k α^{2k−1}/(2k)!
            f += sign * pow * alpha / fact_even;
            // f' term: (−1)^k (2k−1) α^{2k−2}/(2k)!
            fp += sign * (2.0 * kk - 1.0) * pow / fact_even;
            // g term: (−1)^k α^{2k}/(2k+1)!
            g += sign * pow * a2 / fact_odd;
            // g' term: (−1)^k 2k α^{2k−1}/(2k+1)!
            gp += sign * 2.0 * kk * pow * alpha / fact_odd;
            pow *= a2;
            sign = -sign;
        }
        (f, g, fp, gp)
    } else {
        let (s, c) = alpha.sin_cos();
        let sh = (0.5 * alpha).sin();
        // cos α − 1 = −2 sin²(α/2) avoids the cancellation of the direct form.
        let f = -2.0 * sh * sh / alpha;
        let g = s / alpha;
        let fp = (-alpha * s + 2.0 * sh * sh) / (alpha * alpha);
        let gp = (alpha * c - s) / (alpha * alpha);
        (f, g, fp, gp)
    }
}

impl Default for Segment {
    /// The reference SLU of Kapoor, Simaan & Taylor: L = 45 mm, r = 10 mm, 3 backbones.
    fn default() -> Self {
        Segment {
            length: 0.045,
            pitch_radius: 0.010,
            backbones: 3,
        }
    }
}

/// One evaluation of a segment at `(θL, δ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentPose {
    /// Position of the end-disk centre in {b}, m.
    pub position: Vec3,
    /// `R_b_g`.
    pub rotation: Mat3,
    /// Columns `[∂/∂θL, ∂/∂δ]` of the twist `[v; ω]` of {g} relative to {b}, in {b}.
    pub jacobian: [[f64; 6]; 2],
}

impl Segment {
    /// End-disk pose and Jacobian at `theta_l`, `delta` (rad).
    pub fn evaluate(&self, theta_l: f64, delta: f64) -> SegmentPose {
        let l = self.length;
        let alpha = theta_l - core::f64::consts::FRAC_PI_2;
        let (f, g, fp, gp) = shape_functions(alpha);
        let rz = geom::rot_z(-delta);
        let p_s = [l * f, 0.0, l * g];
        let position = geom::mul_vec(&rz, &p_s);
        let rotation = geom::mul(
            &geom::mul(&rz, &geom::rot_y(core::f64::consts::FRAC_PI_2 - theta_l)),
            &geom::rot_z(delta),
        );
        // ∂/∂θL: v = R(z,−δ) L [f', 0, g'], ω = −R(z,−δ) ŷ.
        let v_t = geom::mul_vec(&rz, &[l * fp, 0.0, l * gp]);
        let w_t = geom::scale(&geom::col(&rz, 1), -1.0);
        // ∂/∂δ: v = −ẑ × p_b, ω = −ẑ + R ẑ (eq 8 read from eq 4).
        let z = [0.0, 0.0, 1.0];
        let v_d = geom::scale(&geom::cross(&z, &position), -1.0);
        let w_d = geom::sub(&geom::col(&rotation, 2), &z);
        SegmentPose {
            position,
            rotation,
            jacobian: [
                [v_t[0], v_t[1], v_t[2], w_t[0], w_t[1], w_t[2]],
                [v_d[0], v_d[1], v_d[2], w_d[0], w_d[1], w_d[2]],
            ],
        }
    }

    /// Angular position of backbone `i` (0-based) on the base disk, rad.
    pub fn backbone_angle(&self, i: usize) -> f64 {
        i as f64 * core::f64::consts::TAU / self.backbones as f64
    }

    /// Length of backbone `i` (eq 3), m.
    pub fn backbone_length(&self, i: usize, theta_l: f64, delta: f64) -> f64 {
        let alpha = theta_l - core::f64::consts::FRAC_PI_2;
        self.length + self.pitch_radius * (delta + self.backbone_angle(i)).cos() * alpha
    }

    /// Row `i` of J_lψ (eq 13): `[∂L_i/∂θL, ∂L_i/∂δ]`.
    pub fn backbone_jacobian(&self, i: usize, theta_l: f64, delta: f64) -> [f64; 2] {
        let alpha = theta_l - core::f64::consts::FRAC_PI_2;
        let di = delta + self.backbone_angle(i);
        [
            self.pitch_radius * di.cos(),
            -self.pitch_radius * di.sin() * alpha,
        ]
    }

    /// The disk frame at arc length `s ∈ [0, L]` of the central backbone, with its
    /// Jacobian in `(θL, δ)`: the segment cut at `s` bends to `θ(s) = π/2 + α s/L`, so its
    /// θL column is the cut segment's scaled by `s/L` and its δ column is the cut
    /// segment's. At `s = L` it is [`Segment::evaluate`] itself (the end disk).
    pub fn evaluate_at(&self, s: f64, theta_l: f64, delta: f64) -> SegmentPose {
        if s <= 0.0 {
            return SegmentPose {
                position: [0.0; 3],
                rotation: geom::IDENTITY,
                jacobian: [[0.0; 6]; 2],
            };
        }
        if s >= self.length {
            return self.evaluate(theta_l, delta);
        }
        let frac = s / self.length;
        let part = Segment { length: s, ..*self };
        let theta_s =
            core::f64::consts::FRAC_PI_2 + (theta_l - core::f64::consts::FRAC_PI_2) * frac;
        let mut e = part.evaluate(theta_s, delta);
        for v in e.jacobian[0].iter_mut() {
            *v *= frac;
        }
        e
    }

    /// Point of the central backbone at arc length `s ∈ [0, L]` and the disk frame there
    /// (the segment cut at `s`), in {b}. Used to trace the backbones independently of eq 3.
    pub fn disk_at(&self, s: f64, theta_l: f64, delta: f64) -> (Vec3, Mat3) {
        let frac = s / self.length;
        let part = Segment { length: s, ..*self };
        // θ(s) = π/2 + α s/L: a cut segment of length s with end angle π/2 + α·frac.
        let theta_s =
            core::f64::consts::FRAC_PI_2 + (theta_l - core::f64::consts::FRAC_PI_2) * frac;
        if s == 0.0 {
            return ([0.0; 3], geom::IDENTITY);
        }
        let e = part.evaluate(theta_s, delta);
        (e.position, e.rotation)
    }
}
