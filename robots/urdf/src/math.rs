//! Small fixed-size rigid-body math: 3-vectors and rigid transforms with a row-major
//! 3×3 rotation. Hand-written (no linear-algebra crate) so that the kinematics pass is a
//! few dozen multiply-adds per joint with nothing on the heap.

/// A 3-vector.
pub(crate) type Vec3 = [f64; 3];

pub(crate) fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

pub(crate) fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// A rigid transform x ↦ R·x + p. `c[j]` is column j of R: stored by columns because
/// every product here is a combination of columns (vectorizes as whole-column ops).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Transform {
    pub c: [Vec3; 3],
    pub p: Vec3,
}

#[inline]
fn axpy3(a: f64, x: Vec3, b: f64, y: Vec3, c: f64, z: Vec3) -> Vec3 {
    [
        a * x[0] + b * y[0] + c * z[0],
        a * x[1] + b * y[1] + c * z[1],
        a * x[2] + b * y[2] + c * z[2],
    ]
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        c: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        p: [0.0; 3],
    };

    /// A pure rotation with the given columns.
    pub fn rotation(c: [Vec3; 3]) -> Transform {
        Transform { c, p: [0.0; 3] }
    }

    /// R[i][j], row i, column j.
    #[cfg(test)]
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.c[j][i]
    }

    /// URDF `<origin xyz rpy>`: Trans(xyz) · Rz(yaw) · Ry(pitch) · Rx(roll), the
    /// fixed-axis roll-pitch-yaw of the URDF spec.
    pub fn from_xyz_rpy(xyz: Vec3, rpy: Vec3) -> Transform {
        let (sr, cr) = rpy[0].sin_cos();
        let (sp, cp) = rpy[1].sin_cos();
        let (sy, cy) = rpy[2].sin_cos();
        let c = [
            [cy * cp, sy * cp, -sp],
            [cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr],
            [cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr],
        ];
        Transform { c, p: xyz }
    }

    /// The composition `self · other` (apply `other` first).
    #[inline]
    pub fn mul(&self, o: &Transform) -> Transform {
        let q = self.rotate(o.p);
        Transform {
            c: [
                self.rotate(o.c[0]),
                self.rotate(o.c[1]),
                self.rotate(o.c[2]),
            ],
            p: [q[0] + self.p[0], q[1] + self.p[1], q[2] + self.p[2]],
        }
    }

    /// `R·v` (a direction: no translation).
    #[inline]
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        axpy3(v[0], self.c[0], v[1], self.c[1], v[2], self.c[2])
    }

    /// The rotation's third column: where this frame's z axis points.
    #[inline]
    pub fn z_axis(&self) -> Vec3 {
        self.c[2]
    }

    /// `self = self · Rz(θ)` given (sin θ, cos θ): only the first two columns change.
    #[inline]
    pub fn rotate_about_local_z(&mut self, s: f64, c: f64) {
        let (x, y) = (self.c[0], self.c[1]);
        for i in 0..3 {
            self.c[0][i] = c * x[i] + s * y[i];
            self.c[1][i] = c * y[i] - s * x[i];
        }
    }

    /// `self = self · Trans(0, 0, d)`: a slide along this frame's z axis.
    #[inline]
    pub fn slide_along_local_z(&mut self, d: f64) {
        for i in 0..3 {
            self.p[i] += d * self.c[2][i];
        }
    }

    /// The rotation's transpose as a transform (the inverse of a pure rotation).
    pub fn rotation_transposed(&self) -> Transform {
        let c = &self.c;
        Transform::rotation([
            [c[0][0], c[1][0], c[2][0]],
            [c[0][1], c[1][1], c[2][1]],
            [c[0][2], c[1][2], c[2][2]],
        ])
    }

    /// Writes the homogeneous 4×4 matrix, column-major.
    #[inline]
    pub fn write_column_major(&self, out: &mut [f64; 16]) {
        for j in 0..3 {
            out[4 * j..4 * j + 3].copy_from_slice(&self.c[j]);
            out[4 * j + 3] = 0.0;
        }
        out[12..15].copy_from_slice(&self.p);
        out[15] = 1.0;
    }
}

/// A rotation whose third column is the unit vector `a`, so that a rotation (or slide)
/// about `a` becomes one about z: Rot(a, θ) = B·Rz(θ)·Bᵀ. Axis-aligned `a` (the common
/// case) gives a signed permutation matrix, exact in floating point.
pub(crate) fn basis_with_z(a: Vec3) -> [Vec3; 3] {
    if a == [0.0, 0.0, 1.0] {
        return Transform::IDENTITY.c;
    }
    // Start u from the coordinate axis least aligned with a (well conditioned), then
    // remove its component along a.
    let mut k = 0;
    for i in 1..3 {
        if a[i].abs() < a[k].abs() {
            k = i;
        }
    }
    let mut e = [0.0; 3];
    e[k] = 1.0;
    let d = dot(e, a);
    let u = [e[0] - d * a[0], e[1] - d * a[1], e[2] - d * a[2]];
    let u = scale(u, 1.0 / norm(u));
    [u, cross(a, u), a]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Transform, b: &Transform, tol: f64) -> bool {
        (0..3).all(|i| {
            (a.p[i] - b.p[i]).abs() <= tol && (0..3).all(|j| (a.at(i, j) - b.at(i, j)).abs() <= tol)
        })
    }

    #[test]
    fn rpy_is_rz_ry_rx() {
        let rz = Transform::from_xyz_rpy([0.0; 3], [0.0, 0.0, 0.3]);
        let ry = Transform::from_xyz_rpy([0.0; 3], [0.0, -0.7, 0.0]);
        let rx = Transform::from_xyz_rpy([0.0; 3], [1.1, 0.0, 0.0]);
        let all = Transform::from_xyz_rpy([0.0; 3], [1.1, -0.7, 0.3]);
        assert!(close(&rz.mul(&ry).mul(&rx), &all, 1e-15));
        // Rx by a quarter turn sends y to z.
        let q = Transform::from_xyz_rpy([0.0; 3], [std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        let y = q.rotate([0.0, 1.0, 0.0]);
        assert!((y[2] - 1.0).abs() < 1e-15 && y[0].abs() < 1e-15 && y[1].abs() < 1e-15);
    }

    #[test]
    fn basis_is_a_rotation_with_z_on_the_axis() {
        let n = (0.3f64 * 0.3 + 0.5 * 0.5 + 0.8 * 0.8).sqrt();
        for a in [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.3 / n, -0.5 / n, 0.8 / n],
        ] {
            let b = Transform::rotation(basis_with_z(a));
            assert_eq!(
                b.z_axis().map(|x| (x * 1e12).round()),
                a.map(|x| (x * 1e12).round())
            );
            let btb = b.rotation_transposed().mul(&b);
            assert!(close(&btb, &Transform::IDENTITY, 1e-15), "{a:?}");
            let det = dot(cross(b.c[0], b.c[1]), a);
            assert!((det - 1.0).abs() < 1e-15, "{a:?}: not right-handed");
        }
    }

    #[test]
    fn local_z_moves() {
        let t = Transform::from_xyz_rpy([1.0, 2.0, 3.0], [0.2, 0.4, -0.9]);
        let (s, c) = 0.7f64.sin_cos();
        let mut a = t;
        a.rotate_about_local_z(s, c);
        let b = t.mul(&Transform::from_xyz_rpy([0.0; 3], [0.0, 0.0, 0.7]));
        assert!(close(&a, &b, 1e-15));
        let mut a = t;
        a.slide_along_local_z(0.25);
        let b = t.mul(&Transform::from_xyz_rpy([0.0, 0.0, 0.25], [0.0; 3]));
        assert!(close(&a, &b, 1e-15));
    }
}

/// (sin x, cos x), sharing one range reduction (std computes them separately, and the
/// two calls are a third of an evaluation). fdlibm's kernels (its coefficients, in shortest round-trip form) on [−π/4, π/4] after a
/// three-part Cody–Waite reduction by π/2, exact in its first two products for
/// |x| < 2^20; within 1–2 ulp of std. Large or non-finite x go to std.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of π/2
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
    const PIO2_2T: f64 = 2.022_266_248_795_950_6e-21; // π/2 − (PIO2_1 + PIO2_2)
                                                      // (NaN fails the test too.)
    if x.abs().partial_cmp(&1.0e5) != Some(std::cmp::Ordering::Less) {
        return x.sin_cos();
    }
    // Round to nearest by the 1.5·2^52 trick (f64::round is a libm call without SSE4.1).
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let n = (x * INV_PIO2 + SHIFT) - SHIFT;
    let y = ((x - n * PIO2_1) - n * PIO2_2) - n * PIO2_2T;
    let (s, c) = (kernel_sin(y), kernel_cos(y));
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// sin on [−π/4, π/4] (fdlibm __kernel_sin, no tail).
#[inline]
fn kernel_sin(x: f64) -> f64 {
    const S1: f64 = -0.166_666_666_666_666_32;
    const S2: f64 = 0.008_333_333_333_322_49;
    const S3: f64 = -0.000_198_412_698_298_579_5;
    const S4: f64 = 2.755_731_370_707_006_8e-6;
    const S5: f64 = -2.505_076_025_340_686_3e-8;
    const S6: f64 = 1.589_690_995_211_55e-10;
    let z = x * x;
    let v = z * x;
    let r = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
    x + v * (S1 + z * r)
}

/// cos on [−π/4, π/4] (fdlibm __kernel_cos, no tail).
#[inline]
fn kernel_cos(x: f64) -> f64 {
    const C1: f64 = 0.041_666_666_666_666_6;
    const C2: f64 = -0.001_388_888_888_887_411;
    const C3: f64 = 2.480_158_728_947_673e-5;
    const C4: f64 = -2.755_731_435_139_066_3e-7;
    const C5: f64 = 2.087_572_321_298_175e-9;
    const C6: f64 = -1.135_964_755_778_819_5e-11;
    let z = x * x;
    let r = z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + z * r)
}

#[cfg(test)]
mod sin_cos_tests {
    use super::sin_cos;

    #[test]
    fn matches_std_within_two_ulp() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst: f64 = 0.0;
        for i in 0..400_000 {
            let range = [4.0, 50.0, 1.0e5, 1.0e-3][i % 4];
            let x = (2.0 * next() - 1.0) * range;
            let (a, b) = sin_cos(x);
            let (c, d) = x.sin_cos();
            worst = worst.max((a - c).abs()).max((b - d).abs());
        }
        for k in -1000..=1000 {
            // Near multiples of π/2, where the reduction cancels.
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            for x in [x, x + 1e-9, x - 3e-12] {
                let (a, b) = sin_cos(x);
                let (c, d) = x.sin_cos();
                worst = worst.max((a - c).abs()).max((b - d).abs());
            }
        }
        assert!(worst <= 2.0 * f64::EPSILON, "worst |difference| {worst:e}");
        for x in [f64::NAN, f64::INFINITY, -f64::INFINITY] {
            assert!(sin_cos(x).0.is_nan() && sin_cos(x).1.is_nan());
        }
        assert_eq!(sin_cos(2.0e5), 2.0e5f64.sin_cos());
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }
}
