//! Tests of the clearance geometry through its public API, against an independent brute
//! force: golden-section search of the convex `t ↦ dist(a(t), segment b)` (the distance
//! from a point moving along a line to a convex set is convex in t), both ways round, the
//! inner distance by plain clamped projection. Every evaluated value is a real distance
//! between points of the two segments, so the brute force is an upper bound of the true
//! minimum to rounding, and convexity makes it converge to it.
//!
//! Tolerances are relative to the pair's scale `S` = the largest |coordinate| (rounding in
//! the inputs is ε·S, ε = 2.2e-16): the closed form may differ from the brute force by at
//! most `1e-12 · S` either way (the brief's bound). That covers a few ulps of S for
//! evaluating a distance from coordinates (≈ 1e-15 S), the parallel rule's
//! `PARALLEL_SIN · overlap / 2 ≤ 5e-13 S`, and the golden section's own few-ulp stalls on
//! flat minima, while a wrong case (an unclamped parameter, a wrong end) errs by far more.
//! Sharper, per case: outside `Case::Parallel` the difference must stay below `5e-14 · S`
//! (≈ 200 ulps; observed ≤ 5e-15 S, at 1e3 m offsets), and in it below the midpoint
//! rule's own `sin θ · overlap / 2` plus that.
//!
//! The tests: 1. brute force on 10⁴ pairs of twelve kinds (general, parallel same and
//! opposite, apart, collinear, exactly axis-parallel, crossing, touching, degenerate,
//! nearly parallel, 1e3 m against 1e-6 m, scaled and shifted) and on 2·10⁴ nearly parallel
//! pairs; 2. the distance rate against central differences (h = 1e-7 m) for segments,
//! points and polylines, and the row against the rate through Jacobians; 3. a segment
//! turned through parallel in 10⁴ steps in seven set-ups, twice (in the world axes and in
//! a random frame); 4. polylines against the minimum over their segment pairs; 5. point
//! cases and contact normals by hand; 6. non-finite and out-of-range input. The benchmark
//! is ignored by default: `cargo test --release -- --ignored --nocapture bench`.

use fulcrum_plugin_clearance::geometry::*;

// ---- support -----------------------------------------------------------------------------

/// xorshift64*, deterministic.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn vec(&mut self, r: f64) -> Vec3 {
        [self.range(-r, r), self.range(-r, r), self.range(-r, r)]
    }
    fn dir(&mut self) -> Vec3 {
        loop {
            let v = self.vec(1.0);
            let n = norm(v);
            if n > 0.1 && n <= 1.0 {
                return scale(v, 1.0 / n);
            }
        }
    }
    /// A unit vector perpendicular to unit u.
    fn perp(&mut self, u: Vec3) -> Vec3 {
        loop {
            let v = self.dir();
            let p = sub(v, scale(u, dot(u, v)));
            if norm(p) > 0.1 {
                return scale(p, 1.0 / norm(p));
            }
        }
    }
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
fn dist(a: Vec3, b: Vec3) -> f64 {
    norm(sub(a, b))
}
fn lerp(p0: Vec3, p1: Vec3, t: f64) -> Vec3 {
    add(p0, scale(sub(p1, p0), t))
}
/// Rotates local coordinates into the frame (origin, e0, e1, e2).
fn place(f: &(Vec3, Vec3, Vec3, Vec3), x: Vec3) -> Vec3 {
    add(
        f.0,
        add(scale(f.1, x[0]), add(scale(f.2, x[1]), scale(f.3, x[2]))),
    )
}

/// Distance from p to segment q0→q1 by clamped projection (independent of the library).
fn point_seg(p: Vec3, q0: Vec3, q1: Vec3) -> f64 {
    let d = sub(q1, q0);
    let e = dot(d, d);
    let t = if e > 0.0 {
        (dot(sub(p, q0), d) / e).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, lerp(q0, q1, t))
}

/// The smallest value of convex f on [0, 1] seen by a golden-section search (ends included).
fn golden_min(f: impl Fn(f64) -> f64) -> f64 {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0, 1.0);
    let mut best = f(0.0).min(f(1.0));
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..100 {
        best = best.min(f1).min(f2);
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    best.min(f1).min(f2)
}

fn brute(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> f64 {
    let one = golden_min(|t| point_seg(lerp(p0, p1, t), q0, q1));
    let two = golden_min(|t| point_seg(lerp(q0, q1, t), p0, p1));
    one.min(two)
}

fn scale_of(points: &[Vec3]) -> f64 {
    let m = points
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    m.max(f64::MIN_POSITIVE)
}

/// Checks that c describes real points at its parameters, consistently.
fn check_consistent(c: &Closest, p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3, what: &str) {
    let s = scale_of(&[p0, p1, q0, q1]);
    let tol = 8.0 * f64::EPSILON * s;
    assert!(c.is_valid(), "{what}: {c:?}");
    assert!(
        (0.0..=1.0).contains(&c.a_t) && (0.0..=1.0).contains(&c.b_t),
        "{what}: {c:?}"
    );
    assert!(
        dist(c.on_a, lerp(p0, p1, c.a_t)) <= tol,
        "{what}: on_a off a_t: {c:?}"
    );
    assert!(
        dist(c.on_b, lerp(q0, q1, c.b_t)) <= tol,
        "{what}: on_b off b_t: {c:?}"
    );
    assert!(
        (c.distance - dist(c.on_a, c.on_b)).abs() <= tol,
        "{what}: {c:?}"
    );
    assert!(
        (norm(c.normal) - 1.0).abs() <= 1e-12,
        "{what}: normal not unit: {c:?}"
    );
    if c.distance > 1e-9 * s {
        let sep = sub(c.on_a, c.on_b);
        assert!(
            dot(c.normal, sep) >= c.distance * (1.0 - 1e-9),
            "{what}: {c:?}"
        );
    }
}

// ---- 1. against brute force --------------------------------------------------------------

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    General,
    ParallelSame,
    ParallelOpposite,
    ParallelApart,
    Collinear,
    AxisParallel,
    Crossing,
    Touching,
    Degenerate,
    NearlyParallel,
    LongShort,
    Scaled,
}

const KINDS: [Kind; 12] = [
    Kind::General,
    Kind::ParallelSame,
    Kind::ParallelOpposite,
    Kind::ParallelApart,
    Kind::Collinear,
    Kind::AxisParallel,
    Kind::Crossing,
    Kind::Touching,
    Kind::Degenerate,
    Kind::NearlyParallel,
    Kind::LongShort,
    Kind::Scaled,
];

/// A pair of parallel segments along u: a = [0, la] u, b = off + [x, x + lb] (±u).
fn parallel_pair(r: &mut Rng, u: Vec3, off: Vec3, x: f64, lb: f64, flip: bool) -> [Vec3; 4] {
    let c = r.vec(1.0);
    let la = r.range(0.1, 1.5);
    let (b0, b1) = if flip { (x + lb, x) } else { (x, x + lb) };
    [
        c,
        add(c, scale(u, la)),
        add(c, add(off, scale(u, b0))),
        add(c, add(off, scale(u, b1))),
    ]
}

#[allow(clippy::needless_range_loop)] // as in the workspace: indexes read better here
fn make_pair(r: &mut Rng, kind: Kind) -> [Vec3; 4] {
    match kind {
        Kind::General => [r.vec(1.0), r.vec(1.0), r.vec(1.0), r.vec(1.0)],
        Kind::ParallelSame | Kind::ParallelOpposite | Kind::ParallelApart | Kind::Collinear => {
            let u = r.dir();
            let off = if kind == Kind::Collinear {
                [0.0; 3]
            } else {
                scale(r.perp(u), r.range(0.0, 0.5))
            };
            let lb = r.range(0.05, 1.0);
            // a has length in [0.1, 1.5] (drawn inside), so x ∈ [-lb, 0.1] always overlaps.
            let x = if kind == Kind::ParallelApart {
                if r.below(2) == 0 {
                    -lb - r.range(0.01, 0.5)
                } else {
                    1.5 + r.range(0.01, 0.5)
                }
            } else if kind == Kind::Collinear && r.below(3) == 0 {
                1.5 + r.range(0.0, 0.5)
            } else {
                r.range(-lb, 0.1)
            };
            let flip =
                kind == Kind::ParallelOpposite || (kind != Kind::ParallelSame && r.below(2) == 0);
            parallel_pair(r, u, off, x, lb, flip)
        }
        Kind::AxisParallel => {
            // Exactly parallel (one world axis), quantised coordinates: no rounding at all.
            let k = r.below(3) as usize;
            let q = |r: &mut Rng| (r.range(-8.0, 8.0) * 8.0).round() / 64.0;
            let mut p = [[0.0; 3]; 4];
            for v in p.iter_mut() {
                *v = [q(r), q(r), q(r)];
            }
            for j in 0..3 {
                if j != k {
                    p[1][j] = p[0][j];
                    p[3][j] = p[2][j];
                }
            }
            p
        }
        Kind::Crossing => {
            let c = r.vec(1.0);
            let (ua, ub) = (r.dir(), r.dir());
            let (la, lb) = (r.range(0.1, 2.0), r.range(0.1, 2.0));
            let (sa, sb) = (r.range(0.01, 0.99), r.range(0.01, 0.99));
            [
                sub(c, scale(ua, sa * la)),
                add(c, scale(ua, (1.0 - sa) * la)),
                sub(c, scale(ub, sb * lb)),
                add(c, scale(ub, (1.0 - sb) * lb)),
            ]
        }
        Kind::Touching => {
            let [p0, p1, _, _] = make_pair(r, Kind::General);
            let other = r.vec(1.0);
            match r.below(4) {
                0 => [p0, p1, p1, other],                        // end to end
                1 => [p0, p1, other, p0],                        // end to end, other order
                2 => [p0, p1, lerp(p0, p1, r.unit()), other],    // b's end on a
                _ => [lerp(other, p1, r.unit()), p0, other, p1], // a's start on b
            }
        }
        Kind::Degenerate => {
            let [p0, p1, q0, q1] = make_pair(r, Kind::General);
            match r.below(3) {
                0 => [p0, p0, q0, q1],
                1 => [p0, p1, q0, q0],
                _ => [p0, p0, q0, q0],
            }
        }
        Kind::NearlyParallel => {
            let u = r.dir();
            let w = r.perp(u);
            let angle = if r.below(3) == 0 {
                1e-9
            } else {
                10f64.powf(r.range(-13.0, -1.0))
            };
            let ub = add(scale(u, angle.cos()), scale(w, angle.sin()));
            let n = cross(u, w);
            let gap = if r.below(3) == 0 {
                0.0
            } else {
                10f64.powf(r.range(-12.0, 0.0))
            };
            // b passes over a's point at `at`, offset `gap` along the common normal.
            let c = r.vec(1.0);
            let la = r.range(0.1, 1.5);
            let at = add(c, scale(u, r.range(-0.5, 2.0) * la));
            let cb = add(at, scale(n, gap));
            let (lb, sb) = (r.range(0.1, 1.5), r.range(-0.5, 1.5));
            [
                c,
                add(c, scale(u, la)),
                sub(cb, scale(ub, sb * lb)),
                add(cb, scale(ub, (1.0 - sb) * lb)),
            ]
        }
        Kind::LongShort => {
            let u = r.dir();
            let c = r.vec(1e3);
            let (p0, p1) = (c, add(c, scale(u, 1e3)));
            let near = lerp(p0, p1, r.range(-0.01, 1.01));
            let q0 = add(near, scale(r.dir(), 10f64.powf(r.range(-9.0, 0.0))));
            let q1 = add(q0, scale(r.dir(), 1e-6));
            if r.below(2) == 0 {
                [p0, p1, q0, q1]
            } else {
                [q0, q1, p0, p1]
            }
        }
        Kind::Scaled => {
            let inner = KINDS[r.below(11) as usize];
            let k = 10f64.powf(r.range(-3.0, 3.0));
            let shift = r.vec(1e3);
            let p = make_pair(r, inner);
            [0, 1, 2, 3].map(|i| add(shift, scale(p[i], k)))
        }
    }
}

#[test]
fn segment_pairs_match_brute_force() {
    let mut r = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut worst_over, mut worst_under) = (0.0f64, 0.0f64);
    let mut worst_parallel_excess = f64::NEG_INFINITY;
    let mut cases = std::collections::HashMap::new();
    let mut per_kind = std::collections::BTreeMap::new();
    for i in 0..10_000 {
        let kind = KINDS[i % KINDS.len()];
        let [p0, p1, q0, q1] = make_pair(&mut r, kind);
        let c = segment_segment(p0, p1, q0, q1);
        let what = format!("pair {i} ({kind:?}) {:?}", [p0, p1, q0, q1]);
        check_consistent(&c, p0, p1, q0, q1, &what);
        let s = scale_of(&[p0, p1, q0, q1]);
        let b = brute(p0, p1, q0, q1);
        let err = (c.distance - b) / s;
        worst_over = worst_over.max(err);
        worst_under = worst_under.max(-err);
        if c.case == Case::Parallel {
            // The midpoint rule's own error: θ · overlap / 2 at most (module notes).
            let bound = sin_between(p0, p1, q0, q1) * overlap(p0, p1, q0, q1) / 2.0;
            assert!(
                err.abs() * s <= bound + 5e-14 * s,
                "{what}: {err:e} vs {bound:e}"
            );
            worst_parallel_excess = worst_parallel_excess.max((err.abs() * s - bound) / s);
        } else {
            // Everywhere else the closed form is at rounding level.
            assert!(err.abs() <= 5e-14, "{what}: {err:e}");
        }
        let w = per_kind.entry(format!("{kind:?}")).or_insert(0.0f64);
        *w = w.max(err.abs());
        assert!(
            err <= 1e-12,
            "{what}: closed form {} > brute {b}",
            c.distance
        );
        assert!(
            -err <= 1e-12,
            "{what}: closed form {} < brute {b}",
            c.distance
        );
        *cases.entry(c.case).or_insert(0) += 1;
        match kind {
            Kind::Crossing => assert!(c.distance <= 1e-14 * s, "{what}: {c:?}"),
            Kind::Degenerate => assert!(
                matches!(
                    c.case,
                    Case::PointPoint
                        | Case::PointInterior
                        | Case::PointEnd
                        | Case::InteriorPoint
                        | Case::EndPoint
                ),
                "{what}: {c:?}"
            ),
            Kind::ParallelSame | Kind::ParallelOpposite | Kind::AxisParallel
                if overlap(p0, p1, q0, q1) > 1e-9 =>
            {
                assert_eq!(c.case, Case::Parallel, "{what}")
            }
            Kind::ParallelApart => assert_eq!(c.case, Case::EndEnd, "{what}"),
            _ => {}
        }
    }
    println!("brute force: worst (closed − brute)/S = {worst_over:.3e}, worst (brute − closed)/S = {worst_under:.3e}");
    println!("cases: {cases:?}");
    println!("parallel: worst (|closed − brute| − θ·overlap/2)/S = {worst_parallel_excess:.3e}");
    let per_kind: Vec<String> = per_kind
        .iter()
        .map(|(k, e)| format!("{k} {e:.1e}"))
        .collect();
    println!("worst |closed − brute|/S by kind: {}", per_kind.join(", "));
    for case in [
        Case::InteriorInterior,
        Case::EndInterior,
        Case::InteriorEnd,
        Case::EndEnd,
        Case::Parallel,
        Case::PointPoint,
        Case::PointInterior,
        Case::PointEnd,
        Case::InteriorPoint,
        Case::EndPoint,
    ] {
        assert!(
            cases.get(&case).copied().unwrap_or(0) >= 20,
            "{case:?} seen too rarely: {cases:?}"
        );
    }
}

#[test]
fn nearly_parallel_pairs_match_brute_force() {
    // Angles 1e-14..1e-2 rad, gaps 0 or 1e-14..1 m, b anywhere along a: the regime where
    // the stationary point is ill conditioned.
    let mut r = Rng(42);
    let (mut worst, mut worst_parallel) = (0.0f64, f64::NEG_INFINITY);
    for i in 0..20_000 {
        let u = r.dir();
        let w = r.perp(u);
        let angle = 10f64.powf(r.range(-14.0, -2.0));
        let ub = add(scale(u, angle.cos()), scale(w, angle.sin()));
        let gap = if r.below(4) == 0 {
            0.0
        } else {
            10f64.powf(r.range(-14.0, 0.0))
        };
        let c = r.vec(1.0);
        let la = r.range(0.1, 1.5);
        let over = add(c, scale(u, r.range(-0.5, 1.5) * la));
        let cb = add(over, scale(cross(u, w), gap));
        let (lb, sb) = (r.range(0.1, 1.5), r.range(-0.5, 1.5));
        let p = [
            c,
            add(c, scale(u, la)),
            sub(cb, scale(ub, sb * lb)),
            add(cb, scale(ub, (1.0 - sb) * lb)),
        ];
        let cl = segment_segment(p[0], p[1], p[2], p[3]);
        let what = format!("pair {i}: angle {angle:e} gap {gap:e} {cl:?}");
        check_consistent(&cl, p[0], p[1], p[2], p[3], &what);
        let s = scale_of(&p);
        let err = (cl.distance - brute(p[0], p[1], p[2], p[3])).abs();
        if cl.case == Case::Parallel {
            let bound = sin_between(p[0], p[1], p[2], p[3]) * overlap(p[0], p[1], p[2], p[3]) / 2.0;
            assert!(err <= bound + 1e-14 * s, "{what}: {err:e} vs {bound:e}");
            worst_parallel = worst_parallel.max((err - bound) / s);
        } else {
            assert!(err <= 1e-14 * s, "{what}: {err:e}");
            worst = worst.max(err / s);
        }
    }
    println!("nearly parallel: worst |closed − brute|/S = {worst:.3e} (non-parallel cases), {worst_parallel:.3e} beyond θ·overlap/2 (Parallel)");
}

/// Length of the overlap of b's projection on a's line with a.
fn overlap(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> f64 {
    let d = sub(p1, p0);
    let l = norm(d);
    let u = scale(d, 1.0 / l);
    let (x0, x1) = (dot(sub(q0, p0), u), dot(sub(q1, p0), u));
    (x0.max(x1).min(l) - x0.min(x1).max(0.0)).max(0.0)
}

// ---- 2. the distance rate against finite differences --------------------------------------

fn moved(p: &[Vec3], v: &[Vec3], h: f64) -> Vec<Vec3> {
    p.iter()
        .zip(v)
        .map(|(&p, &v)| add(p, scale(v, h)))
        .collect()
}

fn sin_between(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> f64 {
    let (a, b) = (sub(p1, p0), sub(q1, q0));
    norm(cross(a, b)) / (norm(a) * norm(b))
}

fn interior_ok(t: f64) -> bool {
    t == 0.0 || t == 1.0 || (0.01..=0.99).contains(&t)
}

#[test]
fn distance_rate_matches_finite_differences() {
    const H: f64 = 1e-7;
    let mut r = Rng(0xD1B5_4A32_D192_ED03);
    let mut worst = 0.0f64;
    let mut cases = std::collections::HashMap::new();
    let mut tried = 0;
    while cases.values().sum::<usize>() < 8000 {
        tried += 1;
        assert!(tried < 200_000, "too few usable pairs: {cases:?}");
        // Half general, half nearly crossing so interior-interior is well represented.
        let p: Vec<Vec3> = if tried % 2 == 0 {
            make_pair(&mut r, Kind::General).to_vec()
        } else {
            let [p0, p1, q0, q1] = make_pair(&mut r, Kind::Crossing);
            let lift = scale(r.dir(), r.range(0.05, 0.5));
            vec![p0, p1, add(q0, lift), add(q1, lift)]
        };
        let v: Vec<Vec3> = (0..4).map(|_| r.vec(1.0)).collect();
        let c = segment_segment(p[0], p[1], p[2], p[3]);
        let (pp, pm) = (moved(&p, &v, H), moved(&p, &v, -H));
        let cp = segment_segment(pp[0], pp[1], pp[2], pp[3]);
        let cm = segment_segment(pm[0], pm[1], pm[2], pm[3]);
        // General position: apart, not near parallel, no case change within ±h, interior
        // parameters away from the ends (where the second derivative jumps).
        if c.distance < 0.05
            || sin_between(p[0], p[1], p[2], p[3]) < 0.1
            || cp.case != c.case
            || cm.case != c.case
            || !interior_ok(c.a_t)
            || !interior_ok(c.b_t)
        {
            continue;
        }
        let a = Primitive::Segment(p[0], p[1]);
        let b = Primitive::Segment(p[2], p[3]);
        let terms = distance_rate_weights(&a, &b, &c).expect("valid");
        let rate = distance_rate(c.normal, &terms, |side, k| match side {
            Side::A => v[k],
            Side::B => v[2 + k],
        });
        let fd = (cp.distance - cm.distance) / (2.0 * H);
        let vmax = v.iter().map(|&x| norm(x)).fold(0.0, f64::max);
        let rel = (fd - rate).abs() / vmax;
        worst = worst.max(rel);
        assert!(rel < 1e-6, "FD {fd} vs rate {rate} ({c:?})");
        *cases.entry(c.case).or_insert(0usize) += 1;
    }
    println!("FD: worst |fd − rate| / max|v| = {worst:.3e} over {cases:?}");
    for case in [
        Case::InteriorInterior,
        Case::EndInterior,
        Case::InteriorEnd,
        Case::EndEnd,
    ] {
        assert!(
            cases.get(&case).copied().unwrap_or(0) >= 500,
            "{case:?}: {cases:?}"
        );
    }
}

#[test]
fn distance_rate_of_points_and_polylines_matches_finite_differences() {
    const H: f64 = 1e-7;
    let mut r = Rng(0x2545_F491_4F6C_DD1D);
    let mut worst = 0.0f64;
    let mut used = 0;
    for _ in 0..4000 {
        // a: a polyline of 4 points, or a point; b: a segment.
        let na = if r.below(3) == 0 { 1 } else { 4 };
        let pa: Vec<Vec3> = (0..na).map(|_| r.vec(1.0)).collect();
        let pb = [r.vec(1.0), r.vec(1.0)];
        let va: Vec<Vec3> = (0..na).map(|_| r.vec(1.0)).collect();
        let vb = [r.vec(1.0), r.vec(1.0)];
        let eval = |h: f64| {
            let a = moved(&pa, &va, h);
            let b = moved(&pb, &vb, h);
            let prim = if na == 1 {
                Primitive::Point(a[0])
            } else {
                Primitive::Polyline(&a)
            };
            closest(&prim, &Primitive::Segment(b[0], b[1]))
        };
        let (c, cp, cm) = (eval(0.0), eval(H), eval(-H));
        let same = |x: &Closest| x.case == c.case && x.a_index == c.a_index;
        if c.distance < 0.05
            || !same(&cp)
            || !same(&cm)
            || !interior_ok(c.a_t)
            || !interior_ok(c.b_t)
        {
            continue;
        }
        let a = if na == 1 {
            Primitive::Point(pa[0])
        } else {
            Primitive::Polyline(&pa)
        };
        let b = Primitive::Segment(pb[0], pb[1]);
        let terms = distance_rate_weights(&a, &b, &c).expect("valid");
        let rate = distance_rate(c.normal, &terms, |side, k| match side {
            Side::A => va[k],
            Side::B => vb[k],
        });
        let fd = (cp.distance - cm.distance) / (2.0 * H);
        let rel = (fd - rate).abs();
        worst = worst.max(rel);
        assert!(rel < 1e-6, "FD {fd} vs rate {rate} ({c:?}, {terms:?})");
        used += 1;
    }
    println!("FD points/polylines: worst {worst:.3e} over {used} pairs");
    assert!(used > 1000);
}

#[test]
fn distance_row_is_the_rate_through_jacobians() {
    // ṗ_k = J_k ṡ with random 3 × 5 Jacobians: row · ṡ must be the rate of those velocities.
    let mut r = Rng(77);
    let pts: Vec<Vec3> = (0..5).map(|_| r.vec(1.0)).collect();
    let a = Primitive::Polyline(&pts);
    let b = Primitive::Segment(r.vec(1.0), r.vec(1.0));
    let c = closest(&a, &b);
    let terms = distance_rate_weights(&a, &b, &c).expect("valid");
    let jac: Vec<[[f64; 5]; 3]> = (0..7)
        .map(|_| [0; 3].map(|_| [0; 5].map(|_| r.range(-1.0, 1.0))))
        .collect();
    let jac_of = |side: Side, k: usize| &jac[if side == Side::A { k } else { 5 + k }];
    let sdot: [f64; 5] = [0; 5].map(|_| r.range(-1.0, 1.0));
    let mut row = [0.0; 5];
    add_distance_row(c.normal, &terms, &mut row, |side, k, j| {
        let m = jac_of(side, k);
        [m[0][j], m[1][j], m[2][j]]
    });
    let via_row: f64 = row.iter().zip(&sdot).map(|(a, b)| a * b).sum();
    let rate = distance_rate(c.normal, &terms, |side, k| {
        let m = jac_of(side, k);
        [0, 1, 2].map(|i| (0..5).map(|j| m[i][j] * sdot[j]).sum())
    });
    assert!((via_row - rate).abs() < 1e-14, "{via_row} vs {rate}");
    assert!(rate.abs() > 1e-3, "degenerate test: {rate}");
}

// ---- 3. continuity through parallel ---------------------------------------------------------

struct Sweep {
    /// Pivot of b (local frame: a is [0, 1] along x).
    pivot: Vec3,
    /// b runs from pivot − back·dir to pivot + ahead·dir.
    back: f64,
    ahead: f64,
    /// Rotation plane: dir = (cos φ, sin φ, 0) if in_plane_y, else (cos φ, 0, sin φ).
    in_plane_y: bool,
    flip: bool,
}

#[test]
fn continuous_through_parallel() {
    const STEPS: usize = 10_000;
    const SPAN: f64 = 0.2;
    let dphi = 2.0 * SPAN / STEPS as f64;
    let sweeps = [
        Sweep {
            pivot: [0.7, 0.0, 0.1],
            back: 0.4,
            ahead: 0.4,
            in_plane_y: true,
            flip: false,
        },
        Sweep {
            pivot: [0.7, 0.05, 0.0],
            back: 0.4,
            ahead: 0.4,
            in_plane_y: true,
            flip: false,
        },
        Sweep {
            pivot: [0.7, 0.05, 0.0],
            back: 0.4,
            ahead: 0.4,
            in_plane_y: false,
            flip: false,
        },
        Sweep {
            pivot: [0.2, 0.0, 0.03],
            back: 0.0,
            ahead: 0.6,
            in_plane_y: true,
            flip: false,
        },
        Sweep {
            pivot: [0.5, 0.0, 0.0],
            back: 0.3,
            ahead: 0.8,
            in_plane_y: true,
            flip: false,
        },
        Sweep {
            pivot: [0.9, 0.02, 0.0],
            back: 0.5,
            ahead: 0.2,
            in_plane_y: true,
            flip: true,
        },
        Sweep {
            pivot: [2.0, 0.1, 0.0],
            back: 0.5,
            ahead: 0.5,
            in_plane_y: false,
            flip: false,
        },
    ];
    let mut r = Rng(5);
    let identity = ([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
    let mut report = Vec::new();
    for (n, sw) in sweeps.iter().enumerate() {
        for framed in [false, true] {
            let f = if framed {
                let e0 = r.dir();
                let e1 = r.perp(e0);
                (r.vec(1.0), e0, e1, cross(e0, e1))
            } else {
                identity
            };
            let (a0, a1) = (place(&f, [0.0; 3]), place(&f, [1.0, 0.0, 0.0]));
            let b_at = |phi: f64| {
                let (c, s) = (phi.cos(), phi.sin());
                let dir = if sw.in_plane_y {
                    [c, s, 0.0]
                } else {
                    [c, 0.0, s]
                };
                let dir = if sw.flip { scale(dir, -1.0) } else { dir };
                let q0 = place(&f, sub(sw.pivot, scale(dir, sw.back)));
                let q1 = place(&f, add(sw.pivot, scale(dir, sw.ahead)));
                (q0, q1)
            };
            let sign = if sw.flip { -1.0 } else { 1.0 };
            let bx = [sw.pivot[0] - sign * sw.back, sw.pivot[0] + sign * sw.ahead];
            let ov = (bx[0].max(bx[1]).min(1.0) - bx[0].min(bx[1]).max(0.0)).max(0.0);
            let reach = sw.back.max(sw.ahead); // farthest point of b from the pivot
            let step_bound = reach * dphi * (1.0 + 1e-9) + 1e-14;
            let mut prev: Option<Closest> = None;
            let (mut worst_dd, mut jump_par, mut jump_else) = (0.0f64, 0.0f64, 0.0f64);
            for k in 0..=STEPS {
                let phi = (k as f64 - (STEPS / 2) as f64) * dphi;
                let (q0, q1) = b_at(phi);
                let c = segment_segment(a0, a1, q0, q1);
                let what = format!("sweep {n} framed {framed} step {k} φ {phi:e}");
                check_consistent(&c, a0, a1, q0, q1, &what);
                assert!(
                    (c.distance - brute(a0, a1, q0, q1)).abs() <= 1e-12 * 3.0,
                    "{what}"
                );
                if k == STEPS / 2 && ov > 0.0 {
                    // The documented choice: the middle of the overlap (a is [0, 1] locally).
                    assert_eq!(c.case, Case::Parallel, "{what}");
                    let middle = 0.5 * (bx[0].min(bx[1]).max(0.0) + bx[0].max(bx[1]).min(1.0));
                    assert!((c.a_t - middle).abs() < 1e-12, "{what}: {c:?}");
                }
                if let Some(p) = prev {
                    let dd = (c.distance - p.distance).abs();
                    worst_dd = worst_dd.max(dd / (reach * dphi));
                    assert!(
                        dd <= step_bound,
                        "{what}: distance jumps {dd:e} > {step_bound:e}"
                    );
                    let jump = dist(c.on_a, p.on_a).max(dist(c.on_b, p.on_b));
                    let at_parallel = k == STEPS / 2 || k == STEPS / 2 + 1;
                    // The overlap ends are ov apart; b itself moves by reach·dφ.
                    assert!(
                        jump <= ov + reach * dphi + 1e-12,
                        "{what}: points jump {jump}"
                    );
                    if at_parallel {
                        jump_par = jump_par.max(jump);
                    } else {
                        jump_else = jump_else.max(jump);
                    }
                }
                prev = Some(c);
            }
            report.push(format!(
                "sweep {n}{}: overlap {ov:.2}, max |Δd|/(reach·Δφ) {worst_dd:.6}, point jump at parallel {jump_par:.4}, elsewhere {jump_else:.2e}",
                if framed { " (framed)" } else { "" }
            ));
        }
    }
    println!("{}", report.join("\n"));
}

// ---- 4. polylines --------------------------------------------------------------------------

fn random_polyline(r: &mut Rng) -> Vec<Vec3> {
    let n = r.below(7) as usize;
    let mut v: Vec<Vec3> = Vec::with_capacity(n);
    for i in 0..n {
        // Now and then a repeated point: a zero-length segment inside the polyline.
        if i > 0 && r.below(6) == 0 {
            v.push(v[i - 1]);
        } else {
            v.push(r.vec(1.0));
        }
    }
    v
}

fn segments_of(v: &[Vec3]) -> Vec<(Vec3, Vec3)> {
    match v.len() {
        0 => vec![],
        1 => vec![(v[0], v[0])],
        _ => v.windows(2).map(|w| (w[0], w[1])).collect(),
    }
}

#[test]
fn polylines_are_the_minimum_over_their_segments() {
    let mut r = Rng(0xA076_1D64_78BD_642F);
    let mut checked = 0;
    for round in 0..3000 {
        let pa = random_polyline(&mut r);
        let pb_poly = random_polyline(&mut r);
        let seg = (r.vec(1.0), r.vec(1.0));
        let b_list: Vec<(Primitive, Vec<(Vec3, Vec3)>)> = vec![
            (Primitive::Segment(seg.0, seg.1), vec![seg]),
            (Primitive::Polyline(&pb_poly), segments_of(&pb_poly)),
        ];
        let a = Primitive::Polyline(&pa);
        let sa = segments_of(&pa);
        for (b, sb) in &b_list {
            let c = closest(&a, b);
            if sa.is_empty() || sb.is_empty() {
                assert_eq!(c.case, Case::Empty, "round {round}");
                assert_eq!(c.distance, f64::INFINITY);
                assert!(distance_rate_weights(&a, b, &c).is_none());
                continue;
            }
            // Reference: the first pair with the smallest distance.
            let (mut best, mut arg, mut brute_min) = (f64::INFINITY, (0, 0), f64::INFINITY);
            for (i, &(p0, p1)) in sa.iter().enumerate() {
                for (j, &(q0, q1)) in sb.iter().enumerate() {
                    let d = segment_segment(p0, p1, q0, q1).distance;
                    if d < best {
                        best = d;
                        arg = (i, j);
                    }
                    brute_min = brute_min.min(brute(p0, p1, q0, q1));
                }
            }
            assert_eq!(c.distance, best, "round {round}");
            assert_eq!((c.a_index, c.b_index), arg, "round {round}");
            assert!((c.distance - brute_min).abs() <= 1e-12, "round {round}");
            let (p0, p1) = sa[c.a_index];
            let (q0, q1) = sb[c.b_index];
            check_consistent(&c, p0, p1, q0, q1, &format!("round {round}"));
            // The weights name the vertices of the reported segments.
            let terms = distance_rate_weights(&a, b, &c).expect("valid");
            let vert = |side: Side, k: usize| match (side, b) {
                (Side::A, _) => pa[k],
                (Side::B, Primitive::Segment(x, y)) => [*x, *y][k],
                (Side::B, Primitive::Polyline(v)) => v[k],
                _ => unreachable!(),
            };
            let mut on_a = [0.0; 3];
            let mut on_b = [0.0; 3];
            for t in &terms {
                match t.side {
                    Side::A => on_a = add(on_a, scale(vert(t.side, t.vertex), t.weight)),
                    Side::B => on_b = add(on_b, scale(vert(t.side, t.vertex), -t.weight)),
                }
            }
            assert!(
                dist(on_a, c.on_a) < 1e-14 && dist(on_b, c.on_b) < 1e-14,
                "round {round}"
            );
            checked += 1;
        }
    }
    assert!(checked > 4000, "{checked}");
}

#[test]
fn polyline_reports_the_nearest_segment() {
    // A zigzag in the xy-plane; the probe hovers over the middle of segment 2.
    let zig = [
        [0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
        [3.0, 1.0, 0.0],
        [4.0, 0.0, 0.0],
    ];
    let probe = Primitive::Segment([2.5, 0.5, 0.3], [2.5, 0.5, 2.0]);
    let c = closest(&Primitive::Polyline(&zig), &probe);
    assert_eq!((c.a_index, c.b_index, c.case), (2, 0, Case::InteriorEnd));
    assert!((c.a_t - 0.5).abs() < 1e-15 && c.b_t == 0.0);
    assert!((c.distance - 0.3).abs() < 1e-15);
    let w = distance_rate_weights(&Primitive::Polyline(&zig), &probe, &c).unwrap();
    assert_eq!(
        [w[0].vertex, w[1].vertex, w[2].vertex, w[3].vertex],
        [2, 3, 0, 1]
    );
    // Swapped: the polyline is b.
    let c = closest(&probe, &Primitive::Polyline(&zig));
    assert_eq!((c.a_index, c.b_index, c.case), (0, 2, Case::EndInterior));
    // At a shared vertex the first segment (t = 1) keeps the tie.
    let c = closest(
        &Primitive::Polyline(&zig),
        &Primitive::Point([1.0, 1.0, 0.5]),
    );
    assert_eq!((c.a_index, c.a_t, c.case), (0, 1.0, Case::EndPoint));
}

// ---- 5. point cases ------------------------------------------------------------------------

fn close(a: Vec3, b: Vec3) -> bool {
    dist(a, b) < 1e-15
}

#[test]
fn point_cases() {
    let (x0, x1) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let seg = Primitive::Segment(x0, x1);

    let c = closest(
        &Primitive::Point([1.0, 2.0, 3.0]),
        &Primitive::Point([4.0, 6.0, 3.0]),
    );
    assert_eq!(c.case, Case::PointPoint);
    assert_eq!(c.distance, 5.0);
    assert!(close(c.normal, [-0.6, -0.8, 0.0]));
    assert_eq!((c.a_t, c.b_t), (0.0, 0.0));

    // Projection inside, clamped below, clamped above; then the point as a.
    let c = closest(&Primitive::Point([0.3, 2.0, 0.0]), &seg);
    assert_eq!(c.case, Case::PointInterior);
    assert_eq!(c.distance, 2.0);
    assert!(close(c.on_b, [0.3, 0.0, 0.0]) && (c.b_t - 0.3).abs() < 1e-16);
    assert!(close(c.normal, [0.0, 1.0, 0.0]));
    let c = closest(&Primitive::Point([-1.0, 1.0, 0.0]), &seg);
    assert_eq!((c.case, c.b_t, c.on_b), (Case::PointEnd, 0.0, x0));
    assert!((c.distance - 2f64.sqrt()).abs() < 1e-15);
    let c = closest(&Primitive::Point([3.0, 0.0, 4.0]), &seg);
    assert_eq!((c.case, c.b_t, c.on_b), (Case::PointEnd, 1.0, x1));
    assert!((c.distance - 20f64.sqrt()).abs() < 1e-15);
    let c = closest(&seg, &Primitive::Point([0.25, 0.0, -1.0]));
    assert_eq!(c.case, Case::InteriorPoint);
    assert!(close(c.normal, [0.0, 0.0, 1.0]) && c.a_t == 0.25 && c.distance == 1.0);
    let c = closest(&seg, &Primitive::Point([2.0, 0.0, 0.0]));
    assert_eq!((c.case, c.a_t, c.distance), (Case::EndPoint, 1.0, 1.0));
    assert!(close(c.normal, [-1.0, 0.0, 0.0]));

    // A zero-length segment and a one-point polyline are points at their start.
    let p = [0.5, 0.5, 0.0];
    let as_point = closest(&Primitive::Point(p), &seg);
    let as_seg = closest(&Primitive::Segment(p, p), &seg);
    let as_poly = closest(&Primitive::Polyline(&[p]), &seg);
    assert_eq!(as_point, as_seg);
    assert_eq!(as_point, as_poly);
    // A segment 1e-200 m long is a point too; one 1e-100 m long is not.
    let tiny = closest(&Primitive::Segment(p, [0.5, 0.5, 1e-200]), &seg);
    assert_eq!((tiny.case, tiny.a_t), (Case::PointInterior, 0.0));
    let short = closest(
        &Primitive::Segment([0.5, 0.0, 1.0], [0.5, 1e-100, 1.0]),
        &seg,
    );
    assert_eq!(short.case, Case::EndInterior);

    // Weights: a point's two terms both name vertex 0.
    let c = closest(&Primitive::Point(p), &seg);
    let w = distance_rate_weights(&Primitive::Point(p), &seg, &c).unwrap();
    assert_eq!((w[0].side, w[0].vertex, w[0].weight), (Side::A, 0, 1.0));
    assert_eq!((w[1].side, w[1].vertex, w[1].weight), (Side::A, 0, 0.0));
    assert_eq!((w[2].side, w[2].vertex), (Side::B, 0));
    assert!((w[2].weight + 0.5).abs() < 1e-16 && (w[3].weight + 0.5).abs() < 1e-16);
    // Mismatched primitives: no weights rather than a vertex that does not exist.
    let far = [5.0, 5.0, 5.0];
    let poly = [far, [6.0, 5.0, 5.0], [0.5, 0.1, 0.0], [0.5, 0.2, 0.0]];
    let on_poly = closest(&Primitive::Polyline(&poly), &seg);
    assert!(on_poly.a_index > 0);
    assert!(distance_rate_weights(&Primitive::Point(p), &seg, &on_poly).is_none());
}

#[test]
fn contact_normals() {
    let x = |a: f64, b: f64, c: f64| [a, b, c];
    let check = |p0, p1, q0, q1, case: Case, normal: Vec3| {
        let c = segment_segment(p0, p1, q0, q1);
        assert_eq!(c.distance, 0.0, "{c:?}");
        assert_eq!(c.case, case, "{c:?}");
        assert!(dist(c.normal, normal) < 1e-15, "{c:?} expected {normal:?}");
        assert_eq!(c, segment_segment(p0, p1, q0, q1), "deterministic");
    };
    let r2 = 0.5f64.sqrt();
    // Crossing interiors: the common normal, here with its largest component positive.
    check(
        x(-1., 0., 0.),
        x(1., 0., 0.),
        x(0., -1., 0.),
        x(0., 1., 0.),
        Case::InteriorInterior,
        x(0., 0., 1.),
    );
    check(
        x(-1., 0., 0.),
        x(1., 0., 0.),
        x(0., 1., 0.),
        x(0., -1., 0.),
        Case::InteriorInterior,
        x(0., 0., 1.),
    );
    // An end of a on b's interior: along a's body, perpendicular to b (either end of a).
    check(
        x(0., 0., 0.),
        x(0., 1., 0.),
        x(-1., 0., 0.),
        x(1., 0., 0.),
        Case::EndInterior,
        x(0., 1., 0.),
    );
    check(
        x(0., 1., 0.),
        x(0., 0., 0.),
        x(-1., 0., 0.),
        x(1., 0., 0.),
        Case::EndInterior,
        x(0., 1., 0.),
    );
    check(
        x(0., 0., 0.),
        x(1., 1., 0.),
        x(-1., 0., 0.),
        x(1., 0., 0.),
        Case::EndInterior,
        x(0., 1., 0.),
    );
    // An end of b on a's interior: away from b's body.
    check(
        x(-1., 0., 0.),
        x(1., 0., 0.),
        x(0., 0., 0.),
        x(0., 1., 0.),
        Case::InteriorEnd,
        x(0., -1., 0.),
    );
    // Ends together (an L): from b's side to a's.
    check(
        x(0., 0., 0.),
        x(0., 1., 0.),
        x(0., 0., 0.),
        x(1., 0., 0.),
        Case::EndEnd,
        x(-r2, r2, 0.),
    );
    // Collinear, end to end: along the line, from b to a.
    check(
        x(0., 0., 0.),
        x(1., 0., 0.),
        x(1., 0., 0.),
        x(2., 0., 0.),
        Case::EndEnd,
        x(-1., 0., 0.),
    );
    check(
        x(0., 0., 0.),
        x(1., 0., 0.),
        x(2., 0., 0.),
        x(1., 0., 0.),
        Case::EndEnd,
        x(-1., 0., 0.),
    );
    // Collinear and overlapping: a fixed perpendicular.
    check(
        x(0., 0., 0.),
        x(2., 0., 0.),
        x(1., 0., 0.),
        x(3., 0., 0.),
        Case::Parallel,
        x(0., 0., 1.),
    );
    // A point on a segment, a point at its end, two coincident points.
    let c = closest(
        &Primitive::Point(x(0.5, 0., 0.)),
        &Primitive::Segment(x(0., 0., 0.), x(1., 0., 0.)),
    );
    assert_eq!((c.case, c.normal), (Case::PointInterior, x(0., 0., 1.)));
    let c = closest(
        &Primitive::Point(x(0., 0., 0.)),
        &Primitive::Segment(x(0., 0., 0.), x(0., 1., 0.)),
    );
    assert_eq!((c.case, c.normal), (Case::PointEnd, x(0., -1., 0.)));
    let c = closest(
        &Primitive::Point(x(1., 2., 3.)),
        &Primitive::Point(x(1., 2., 3.)),
    );
    assert_eq!(
        (c.case, c.distance, c.normal),
        (Case::PointPoint, 0.0, x(0., 0., 1.))
    );
    // Just apart, the normal is the separation's direction; just under the threshold the
    // common normal keeps that sign.
    for gap in [1e-9, 1e-13] {
        let c = segment_segment(
            x(-1., 0., -gap),
            x(1., 0., -gap),
            x(0., -1., 0.),
            x(0., 1., 0.),
        );
        assert_eq!(c.case, Case::InteriorInterior);
        assert!(dist(c.normal, x(0., 0., -1.)) < 1e-15, "{gap}: {c:?}");
    }
}

// ---- 6. bad input ----------------------------------------------------------------------------

#[test]
fn bad_input_gives_invalid_never_a_panic() {
    let good = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 1.0],
        [0.0, -1.0, 1.0],
    ];
    for bad in [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1.0000001e150,
        -1e300,
        f64::MAX,
    ] {
        for slot in 0..12 {
            let mut p = good;
            p[slot / 3][slot % 3] = bad;
            let c = segment_segment(p[0], p[1], p[2], p[3]);
            assert_eq!(c.case, Case::Invalid, "{bad} in slot {slot}");
            assert!(c.distance.is_nan() && c.normal[0].is_nan() && c.on_a[0].is_nan());
            let (a, b) = (
                Primitive::Segment(p[0], p[1]),
                Primitive::Segment(p[2], p[3]),
            );
            assert_eq!(closest(&a, &b).case, Case::Invalid);
            assert!(distance_rate_weights(&a, &b, &c).is_none());
            let poly = Primitive::Polyline(&p);
            assert_eq!(
                closest(&poly, &Primitive::Point(good[0])).case,
                Case::Invalid
            );
            assert_eq!(
                closest(&Primitive::Polyline(&[]), &poly).case,
                Case::Invalid
            );
        }
    }
    // Empty: +∞, no weights.
    let e = closest(&Primitive::Polyline(&[]), &Primitive::Point(good[0]));
    assert_eq!((e.case, e.distance), (Case::Empty, f64::INFINITY));
    // Extreme but accepted: ±MAX_COORD, subnormal and tiny coordinates, huge and tiny segments.
    let m = MAX_COORD;
    let tiny = 1e-310;
    let extremes = [
        [[-m, -m, -m], [m, m, m], [m, -m, m], [-m, m, -m]],
        [
            [-m, 0.0, 0.0],
            [m, 0.0, 0.0],
            [0.0, -m, tiny],
            [0.0, m, tiny],
        ],
        [
            [0.0; 3],
            [tiny, 0.0, 0.0],
            [0.0, tiny, 0.0],
            [0.0, 0.0, tiny],
        ],
        [
            [1.0, 1.0, 1.0],
            [1.0, 1.0, 1.0 + 1e-15],
            [1.0, 1.0 + 1e-15, 1.0],
            [m, 0.0, 1.0],
        ],
        [
            [0.0; 3],
            [1e-160, 0.0, 0.0],
            [0.0, 1e-150, 0.0],
            [0.0, 2e-150, 1e-150],
        ],
    ];
    for p in extremes {
        let c = segment_segment(p[0], p[1], p[2], p[3]);
        assert!(c.is_valid() && c.distance >= 0.0, "{p:?}: {c:?}");
        let b = brute(p[0], p[1], p[2], p[3]);
        assert!(
            (c.distance - b).abs() <= 1e-12 * scale_of(&p),
            "{p:?}: {c:?} vs {b}"
        );
    }
}

// ---- benchmark -------------------------------------------------------------------------------

#[test]
#[ignore = "benchmark: cargo test --release -- --ignored --nocapture"]
fn bench_segment_segment() {
    let mut r = Rng(1234);
    let pairs: Vec<[Vec3; 4]> = (0..1024)
        .map(|i| make_pair(&mut r, KINDS[i % 11]))
        .collect();
    let n = 1_000_000;
    let mut sum = 0.0;
    for _ in 0..3 {
        let start = std::time::Instant::now();
        for i in 0..n {
            let [p0, p1, q0, q1] = std::hint::black_box(pairs[i & 1023]);
            sum += std::hint::black_box(segment_segment(p0, p1, q0, q1)).distance;
        }
        let ns = start.elapsed().as_nanos() as f64 / n as f64;
        println!("segment_segment: {ns:.1} ns per call (mixed pairs)");
    }
    let general: Vec<[Vec3; 4]> = (0..1024)
        .map(|_| make_pair(&mut r, Kind::General))
        .collect();
    let start = std::time::Instant::now();
    for i in 0..n {
        let [p0, p1, q0, q1] = std::hint::black_box(general[i & 1023]);
        sum += std::hint::black_box(segment_segment(p0, p1, q0, q1)).distance;
    }
    let ns = start.elapsed().as_nanos() as f64 / n as f64;
    println!("segment_segment: {ns:.1} ns per call (general pairs); checksum {sum:.3}");
}
