//! Geometry of the `clearance` constraint: the minimum distance between two primitives (a
//! point, a segment, a polyline), the closest points, a unit normal, where the closest
//! points sit (segment index and parameter), and the weights that turn the vertices'
//! Jacobians into the one QP row `(Σ_k c_k normalᵀ J_k) ṡ ≥ rhs` the task writes per pair.
//! Pure f64 math on `[f64; 3]` (world frame, metres), no allocation, no panic.
//!
//! **The core**, [`segment_segment`], minimises the convex `|a(s) − b(t)|` over the unit
//! square, `a(s) = p0 + s (p1 − p0)`, `b(t) = q0 + t (q1 − q0)` (Ericson, *Real-Time
//! Collision Detection* §5.1.9; the piecewise cases of DQ Robotics). The minimum is either
//! the lines' stationary point, if it lies inside both segments (interior–interior), or on
//! an edge of the square, i.e. an end of one segment against the other segment, clamped
//! (end–interior, interior–end, end–end). A segment shorter than the normal f64 range
//! (`|p1 − p0|² < f64::MIN_POSITIVE`, ≈ 1.5e-154 m) is its start point, `t = 0` (the
//! point cases). Segments within [`PARALLEL_SIN`] of parallel have no well-defined
//! stationary point: if their projections overlap, the closest points are the middle of
//! the overlap ([`Case::Parallel`], every point of the overlap is at the same distance up to
//! `PARALLEL_SIN · overlap / 2`); if not, the nearest ends (end–end).
//!
//! **Why these formulas.** The stationary point's `s` is where line a crosses the plane
//! through line b spanned by the common normal of the unit directions, `m = û_a × û_b`:
//! `s = ((q0 − p0) × û_b)·m / (|m|² |p1 − p0|)`; not from `ae − b²`, which has lost all its
//! digits by 1e-8 rad. Above [`WELL_CONDITIONED_SIN`] (0.06°) Ericson's clamping follows:
//! clamp s, project a(s) on b, and if that falls off b, clamp t and project back; exact for
//! lines that are not parallel (convexity), one or two projections. Below it `s` is ill
//! conditioned (its error grows like ε / sin θ, along the valley of near-equal distances)
//! and a clamping decision taken on it could land on the wrong edge, so every candidate is
//! evaluated instead: the stationary point if inside both segments (with `t` the projection
//! of `a(s)` on line b, so that an error in `s` only slides the pair along the valley), and
//! the four ends against the other segment; the smallest actual distance wins, the
//! stationary point on ties. Each candidate is a real pair of points on the segments and
//! one of them is the true minimum, so the distance is within a few ulps of the
//! coordinates' scale at every angle above `PARALLEL_SIN` (tested from 1e-12 rad up).
//!
//! **Through parallel** the distance is continuous. The closest points of a nearly parallel
//! pair sit at the overlap end where the lines converge, so as the pair turns through
//! parallel they move from one end of the overlap to the other, via the midpoint at the
//! parallel instant: a jump of at most the overlap length, which is what the geometry
//! implies (at parallel every point of the overlap is a closest point).
//!
//! **Conventions.** `normal` is the unit vector from `on_b` to `on_a`, the gradient of `d`
//! with respect to `on_a`. At contact (`d ≤` [`NORMAL_MIN_DISTANCE`]) that quotient is
//! noise, and a deterministic choice takes over, preferring the side each body is on:
//! where a closest point is a segment's end, the unit vector from that end into the segment
//! says on which side the body lies, so the normal is (a's into-body vector − b's), with the
//! directions of segments touched in their interior projected out (an end of a touching
//! the middle of b gets the normal along a's body, perpendicular to b: the row then stops
//! the end from being pushed through b, where a cross product would let it). If that is
//! zero or shorter than 1e-6 (crossing interiors, a point on a segment, parallel overlap),
//! the normal is the common normal `û_a × û_b`, else a fixed perpendicular of the segment's
//! direction (across the world axis least aligned with it), else +z; these last three are
//! signed so that `normal · (on_a − on_b) ≥ 0`, and if that is exactly 0 so that their
//! largest component is positive. `t ∈ [0, 1]` runs from a segment's start; `End` means `t`
//! is exactly 0 or 1 (for a polyline, possibly an interior vertex); `Point` means a point
//! or zero-length segment. For polylines, segment `i` runs from vertex `i` to `i + 1`; a
//! one-point polyline is a point; ties go to the lowest (a, b) segment pair.
//!
//! **The rate.** While the minimiser is unique (`d > 0` and not parallel-overlapping), the
//! envelope theorem gives `ḋ = normalᵀ (ṗ_a − ṗ_b)` with the closest points held at their
//! parameters, `ṗ_a = (1 − a_t) ṗ(start) + a_t ṗ(end)`: exact to first order, because at an
//! interior parameter the normal is perpendicular to the segment (moving the parameter
//! does not change `d`), and at an end the parameter is pinned. [`distance_rate_weights`]
//! returns those four coefficients with their vertex numbers, and [`add_distance_row`]
//! accumulates the row from the caller's Jacobians. In the parallel-overlap case `d` is not
//! differentiable; the midpoint's rate is the mean of the two overlap ends' rates.
//!
//! **Bad input.** A coordinate that is NaN, infinite or beyond [`MAX_COORD`] (where squared
//! differences could overflow) gives [`Case::Invalid`]: NaN distance, points and normal, and
//! no weights. An empty polyline gives [`Case::Empty`]: distance `+∞` (nothing to keep
//! clear of), NaN points and normal, and no weights.

/// A point or vector in the world frame, metres.
pub type Vec3 = [f64; 3];

/// Sine of the angle below which two segments are treated as parallel. The midpoint of the
/// overlap is then off the true minimum by at most `PARALLEL_SIN · overlap / 2`.
pub const PARALLEL_SIN: f64 = 1e-12;

/// Sine of the angle above which Ericson's clamping is used directly; below it, the
/// stationary point and the four end candidates are compared (see the module notes).
pub const WELL_CONDITIONED_SIN: f64 = 1e-3;

/// Below this distance (m) the normal is not `(on_a − on_b) / d` but the contact choice.
pub const NORMAL_MIN_DISTANCE: f64 = 1e-12;

/// Largest accepted |coordinate| (m); beyond it squared differences could overflow.
pub const MAX_COORD: f64 = 1e150;

/// Shortest into-body vector (unit vectors' difference) taken as a contact normal.
const BODY_MIN: f64 = 1e-6;

/// A point, a segment a→b, or a polyline through points (consecutive segments). A
/// one-point polyline is a point; an empty one has no geometry (`Case::Empty`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive<'a> {
    Point(Vec3),
    Segment(Vec3, Vec3),
    Polyline(&'a [Vec3]),
}

/// Where the two closest points sit. The first word is primitive a's point, the second b's:
/// `Interior` strictly inside its segment, `End` at an end of it, `Point` a point or a
/// zero-length segment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Case {
    InteriorInterior,
    EndInterior,
    InteriorEnd,
    EndEnd,
    /// Parallel segments with overlapping projections: the middle of the overlap.
    Parallel,
    PointPoint,
    PointInterior,
    PointEnd,
    InteriorPoint,
    EndPoint,
    /// A polyline without points: distance `+∞`, NaN points and normal.
    Empty,
    /// Non-finite or out-of-range input: NaN everywhere.
    Invalid,
}

/// The closest points of two primitives and where they sit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// The minimum distance (m), ≥ 0; NaN for `Invalid`, `+∞` for `Empty`.
    pub distance: f64,
    /// The closest point on a.
    pub on_a: Vec3,
    /// The closest point on b.
    pub on_b: Vec3,
    /// Unit vector from `on_b` to `on_a` (the contact choice when `distance` ≈ 0).
    pub normal: Vec3,
    /// Segment of a holding `on_a` (0 for a point or a segment).
    pub a_index: usize,
    /// `on_a = start + a_t · (end − start)` on that segment, `a_t ∈ [0, 1]` (0 for a point).
    pub a_t: f64,
    /// Segment of b holding `on_b`.
    pub b_index: usize,
    /// Parameter of `on_b` along its segment.
    pub b_t: f64,
    pub case: Case,
}

const NAN3: Vec3 = [f64::NAN; 3];

impl Closest {
    /// The result for non-finite or out-of-range input.
    pub const INVALID: Closest = Closest {
        distance: f64::NAN,
        on_a: NAN3,
        on_b: NAN3,
        normal: NAN3,
        a_index: 0,
        a_t: f64::NAN,
        b_index: 0,
        b_t: f64::NAN,
        case: Case::Invalid,
    };

    /// The result when a polyline has no points.
    pub const EMPTY: Closest = Closest {
        distance: f64::INFINITY,
        case: Case::Empty,
        ..Closest::INVALID
    };

    /// Whether this holds a distance and closest points (neither `Empty` nor `Invalid`).
    pub fn is_valid(&self) -> bool {
        !matches!(self.case, Case::Empty | Case::Invalid)
    }

    fn all_finite(&self) -> bool {
        self.distance.is_finite()
            && finite(self.on_a)
            && finite(self.on_b)
            && finite(self.normal)
            && self.a_t.is_finite()
            && self.b_t.is_finite()
    }
}

/// Which primitive a vertex belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    A,
    B,
}

/// One term of the distance rate: `weight · normalᵀ ṗ(side, vertex)`. `vertex` numbers the
/// primitive's points: 0 for a point, 0 and 1 for a segment's start and end, `i` for a
/// polyline's `i`-th point. Weights are `+` on a and `−` on b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateTerm {
    pub side: Side,
    pub vertex: usize,
    pub weight: f64,
}

// ---- the two public entry points ---------------------------------------------------------

/// The closest points of two primitives: the minimum of [`segment_segment`] over all pairs
/// of their segments (a point is a zero-length segment), the first pair on ties, with
/// `a_index` / `b_index` naming the pair.
pub fn closest(a: &Primitive, b: &Primitive) -> Closest {
    if !primitive_in_range(a) || !primitive_in_range(b) {
        return Closest::INVALID;
    }
    let mut best = Closest::EMPTY;
    for i in 0..segment_count(a) {
        let Some((p0, p1)) = segment(a, i) else {
            continue;
        };
        for j in 0..segment_count(b) {
            let Some((q0, q1)) = segment(b, j) else {
                continue;
            };
            let c = segment_segment(p0, p1, q0, q1);
            if c.case == Case::Invalid {
                return c;
            }
            // Strict: the first pair keeps a tie, and anything finite beats EMPTY's +∞.
            if c.distance < best.distance {
                best = Closest {
                    a_index: i,
                    b_index: j,
                    ..c
                };
            }
        }
    }
    best
}

/// The closest points of segments p0→p1 and q0→q1 (see the module notes for the cases).
pub fn segment_segment(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> Closest {
    if ![p0, p1, q0, q1].iter().all(|&p| in_range(p)) {
        return Closest::INVALID;
    }
    let a = Seg::new(p0, p1);
    let b = Seg::new(q0, q1);
    let (s, t, kind) = solve(&a, &b);
    finish(&a, &b, s, t, kind)
}

// ---- the rate --------------------------------------------------------------------------

/// The coefficients of `ḋ = Σ_k weight_k · normalᵀ ṗ(side_k, vertex_k)`: `1 − a_t` and `a_t`
/// on the start and end vertex of a's segment `a_index`, `−(1 − b_t)` and `−b_t` on b's.
/// A point's (or one-point polyline's) two terms both name vertex 0, the second with weight
/// 0. `None` for an `Empty` or `Invalid` result, or if `c` names a segment that `a` or `b`
/// does not have (a result of other primitives): every returned vertex exists.
pub fn distance_rate_weights(a: &Primitive, b: &Primitive, c: &Closest) -> Option<[RateTerm; 4]> {
    if !c.is_valid() || !c.a_t.is_finite() || !c.b_t.is_finite() {
        return None;
    }
    let (a0, a1) = vertices(a, c.a_index)?;
    let (b0, b1) = vertices(b, c.b_index)?;
    let term = |side, vertex, weight| RateTerm {
        side,
        vertex,
        weight,
    };
    Some([
        term(Side::A, a0, 1.0 - c.a_t),
        term(Side::A, a1, c.a_t),
        term(Side::B, b0, -(1.0 - c.b_t)),
        term(Side::B, b1, -c.b_t),
    ])
}

/// `ḋ` for given vertex velocities: `Σ_k weight_k · normalᵀ velocity(side_k, vertex_k)`.
pub fn distance_rate(
    normal: Vec3,
    terms: &[RateTerm; 4],
    mut velocity: impl FnMut(Side, usize) -> Vec3,
) -> f64 {
    terms
        .iter()
        .map(|k| k.weight * dot(normal, velocity(k.side, k.vertex)))
        .sum()
}

/// Adds the distance row to `row` (one entry per joint): `row[j] += Σ_k weight_k ·
/// normalᵀ J_k[:, j]`, where `column(side, vertex, j)` is column j of that vertex's 3 × n
/// linear Jacobian (world frame, `ṗ = J ṡ`). Then `row · ṡ = ḋ`. Terms of weight 0 are
/// skipped (their Jacobian is not asked for); no allocation.
///
/// ```
/// use fulcrum_plugin_clearance::geometry::*;
/// // A tool shaft, whose end points have 3 × 2 Jacobians j0 and j1, against a fixed point.
/// let j0 = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]];
/// let j1 = [[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]];
/// let shaft = Primitive::Segment([0.0, 0.0, 0.0], [0.0, 0.0, 0.1]);
/// let obstacle = Primitive::Point([0.02, 0.0, 0.05]);
/// let c = closest(&shaft, &obstacle);
/// let terms = distance_rate_weights(&shaft, &obstacle, &c).expect("finite input");
/// let mut row = [0.0; 2];
/// add_distance_row(c.normal, &terms, &mut row, |side, vertex, j| match (side, vertex) {
///     (Side::A, 0) => [j0[0][j], j0[1][j], j0[2][j]],
///     (Side::A, _) => [j1[0][j], j1[1][j], j1[2][j]],
///     (Side::B, _) => [0.0; 3], // the obstacle does not move
/// });
/// // Closest at the shaft's middle, normal −x; joint 0 moves both ends along +x, towards it.
/// assert_eq!((c.case, c.a_t), (Case::InteriorPoint, 0.5));
/// assert!((row[0] + 1.0).abs() < 1e-12 && row[1].abs() < 1e-12);
/// // The task's row is then `row · ṡ ≥ rhs`, e.g. rhs = −gain · (d − margin) / Δt.
/// ```
pub fn add_distance_row(
    normal: Vec3,
    terms: &[RateTerm; 4],
    row: &mut [f64],
    mut column: impl FnMut(Side, usize, usize) -> Vec3,
) {
    for k in terms.iter().filter(|k| k.weight != 0.0) {
        for (j, r) in row.iter_mut().enumerate() {
            *r += k.weight * dot(normal, column(k.side, k.vertex, j));
        }
    }
}

// ---- segment-segment ---------------------------------------------------------------------

/// A segment with what the solver needs precomputed.
struct Seg {
    p0: Vec3,
    p1: Vec3,
    d: Vec3,
    len2: f64,
    len: f64,
    /// 1 / len (0 for a point).
    inv_len: f64,
    /// Unit direction; zero for a point.
    u: Vec3,
    /// Too short for a direction (|d|² below the normal range): its start point.
    point: bool,
}

impl Seg {
    fn new(p0: Vec3, p1: Vec3) -> Seg {
        let d = sub(p1, p0);
        let len2 = dot(d, d);
        // Below MIN_POSITIVE, 1/len2 overflows and the direction is rounding noise.
        let point = len2 < f64::MIN_POSITIVE;
        let len = len2.sqrt();
        let inv_len = if point { 0.0 } else { 1.0 / len };
        Seg {
            p0,
            p1,
            d,
            len2,
            len,
            inv_len,
            u: scale(d, inv_len),
            point,
        }
    }

    /// The point at parameter t; exactly p1 at t = 1, so end cases report the vertex itself.
    fn at(&self, t: f64) -> Vec3 {
        if t == 1.0 {
            self.p1
        } else {
            add(self.p0, scale(self.d, t))
        }
    }

    /// Parameter of p's projection on the line (not for a point).
    fn line_param(&self, p: Vec3) -> f64 {
        // A quotient, not a product with 1/len², so that p = p1 gives exactly 1.
        dot(sub(p, self.p0), self.d) / self.len2
    }

    /// Parameter of the point of the segment closest to p.
    fn project(&self, p: Vec3) -> f64 {
        if self.point {
            0.0
        } else {
            clamp01(self.line_param(p))
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Regular,
    /// Parallel with overlapping projections: the overlap's midpoint.
    Parallel,
}

/// The closest parameters (s on a, t on b).
fn solve(a: &Seg, b: &Seg) -> (f64, f64, Kind) {
    if a.point {
        return (0.0, b.project(a.p0), Kind::Regular);
    }
    if b.point {
        return (a.project(b.p0), 0.0, Kind::Regular);
    }
    let m = cross(a.u, b.u);
    let mm = dot(m, m);
    if mm <= PARALLEL_SIN * PARALLEL_SIN {
        return match overlap_midpoint(a, b) {
            Some((s, t)) => (s, t, Kind::Parallel),
            None => {
                let (s, t) = best_end(a, b, None);
                (s, t, Kind::Regular)
            }
        };
    }
    let s_line = line_crossing(a, b, m, mm);
    let st = if mm >= WELL_CONDITIONED_SIN * WELL_CONDITIONED_SIN {
        clamped(a, b, s_line)
    } else {
        best_end(a, b, interior(a, b, s_line))
    };
    (st.0, st.1, Kind::Regular)
}

/// The parameter on a of the lines' stationary point: where line a crosses the plane
/// through line b spanned by the common normal m (see the module notes for why this form).
fn line_crossing(a: &Seg, b: &Seg, m: Vec3, mm: f64) -> f64 {
    dot(cross(sub(b.p0, a.p0), b.u), m) * a.inv_len / mm
}

/// Ericson's clamping, exact for lines that are not parallel: clamp s, take the best t for
/// it, and if that t is off the segment, clamp t and take the best s for it. (Convexity: if
/// the best t for the clamped s is below 0, the minimum over the square lies on the edge
/// t = 0, and symmetrically above 1.)
fn clamped(a: &Seg, b: &Seg, s_line: f64) -> (f64, f64) {
    let s = clamp01(s_line);
    let t = b.line_param(a.at(s));
    if t < 0.0 {
        (a.project(b.p0), 0.0)
    } else if t > 1.0 {
        (a.project(b.p1), 1.0)
    } else {
        (s, t)
    }
}

/// The stationary point as a candidate, if it lies strictly inside both segments; t is the
/// projection of a(s) on line b, so that an error in s only slides the pair along the
/// valley of near-equal distances.
fn interior(a: &Seg, b: &Seg, s: f64) -> Option<(f64, f64)> {
    if !(s > 0.0 && s < 1.0) {
        return None;
    }
    let t = b.line_param(a.at(s));
    (t > 0.0 && t < 1.0).then_some((s, t))
}

/// The best of the four end-against-segment candidates, or `seed` if none is strictly closer.
fn best_end(a: &Seg, b: &Seg, seed: Option<(f64, f64)>) -> (f64, f64) {
    let candidates = [
        (0.0, b.project(a.p0)),
        (1.0, b.project(a.p1)),
        (a.project(b.p0), 0.0),
        (a.project(b.p1), 1.0),
    ];
    let mut best = seed.unwrap_or(candidates[0]);
    let mut best_gap = gap2(a, b, best);
    for c in candidates {
        let g = gap2(a, b, c);
        if g < best_gap {
            best = c;
            best_gap = g;
        }
    }
    best
}

/// For parallel segments: the middle of the overlap of b's projection on a with a, if the
/// overlap has positive length; t is that point's projection on b.
fn overlap_midpoint(a: &Seg, b: &Seg) -> Option<(f64, f64)> {
    let x0 = dot(sub(b.p0, a.p0), a.u);
    let x1 = dot(sub(b.p1, a.p0), a.u);
    let lo = x0.min(x1).max(0.0);
    let hi = x0.max(x1).min(a.len);
    if hi > lo {
        let s = clamp01(0.5 * (lo + hi) * a.inv_len);
        Some((s, b.project(a.at(s))))
    } else {
        None
    }
}

fn gap2(a: &Seg, b: &Seg, (s, t): (f64, f64)) -> f64 {
    norm2(sub(a.at(s), b.at(t)))
}

/// Builds the result from the parameters; anything non-finite (an overflow the range check
/// did not foresee) becomes `Invalid` rather than a silent NaN.
fn finish(a: &Seg, b: &Seg, s: f64, t: f64, kind: Kind) -> Closest {
    let on_a = a.at(s);
    let on_b = b.at(t);
    let sep = sub(on_a, on_b);
    let distance = norm(sep);
    let normal = if distance > NORMAL_MIN_DISTANCE {
        scale(sep, 1.0 / distance)
    } else {
        contact_normal(a, s, b, t, kind, sep)
    };
    let c = Closest {
        distance,
        on_a,
        on_b,
        normal,
        a_index: 0,
        a_t: s,
        b_index: 0,
        b_t: t,
        case: classify(a, s, b, t, kind),
    };
    if c.all_finite() {
        c
    } else {
        Closest::INVALID
    }
}

// ---- contact normal and classification ----------------------------------------------------

/// The normal at (near) contact, by the rules of the module notes.
fn contact_normal(a: &Seg, s: f64, b: &Seg, t: f64, kind: Kind, sep: Vec3) -> Vec3 {
    if kind == Kind::Regular {
        let g = body_gap(a, s, b, t);
        let gn = norm(g);
        if gn > BODY_MIN {
            return scale(g, 1.0 / gn);
        }
        if !a.point && !b.point {
            let m = cross(a.u, b.u);
            let mn = norm(m);
            if mn > PARALLEL_SIN {
                return orient(scale(m, 1.0 / mn), sep);
            }
        }
    }
    let axis = if !a.point {
        a.u
    } else if !b.point {
        b.u
    } else {
        return orient([0.0, 0.0, 1.0], sep);
    };
    orient(perpendicular(axis), sep)
}

/// a's into-body vector minus b's, with the directions of segments touched in their
/// interior projected out (their body lies on both sides).
fn body_gap(a: &Seg, s: f64, b: &Seg, t: f64) -> Vec3 {
    let mut g = sub(into_body(a, s), into_body(b, t));
    for (seg, par) in [(a, s), (b, t)] {
        if !seg.point && par > 0.0 && par < 1.0 {
            g = sub(g, scale(seg.u, dot(g, seg.u)));
        }
    }
    g
}

/// Unit vector from an end into the segment; zero for an interior point or a point.
fn into_body(seg: &Seg, t: f64) -> Vec3 {
    if seg.point {
        [0.0; 3]
    } else if t == 0.0 {
        seg.u
    } else if t == 1.0 {
        neg(seg.u)
    } else {
        [0.0; 3]
    }
}

/// n or −n: along `sep` if that decides, else with its largest component positive.
fn orient(n: Vec3, sep: Vec3) -> Vec3 {
    let k = dot(n, sep);
    if k > 0.0 {
        return n;
    }
    if k < 0.0 {
        return neg(n);
    }
    let mut big = 0;
    for i in 1..3 {
        if n[i].abs() > n[big].abs() {
            big = i;
        }
    }
    if n[big] < 0.0 {
        neg(n)
    } else {
        n
    }
}

/// A unit vector perpendicular to unit u: u × (the world axis least aligned with u), whose
/// length is at least √(2/3), so the normalisation is well conditioned.
fn perpendicular(u: Vec3) -> Vec3 {
    let mut k = 0;
    for i in 1..3 {
        if u[i].abs() < u[k].abs() {
            k = i;
        }
    }
    let mut axis = [0.0; 3];
    axis[k] = 1.0;
    let p = cross(u, axis);
    scale(p, 1.0 / norm(p))
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Part {
    Point,
    End,
    Interior,
}

fn part(seg: &Seg, t: f64) -> Part {
    if seg.point {
        Part::Point
    } else if t == 0.0 || t == 1.0 {
        Part::End
    } else {
        Part::Interior
    }
}

fn classify(a: &Seg, s: f64, b: &Seg, t: f64, kind: Kind) -> Case {
    use Part::*;
    if kind == Kind::Parallel {
        return Case::Parallel;
    }
    match (part(a, s), part(b, t)) {
        (Point, Point) => Case::PointPoint,
        (Point, Interior) => Case::PointInterior,
        (Point, End) => Case::PointEnd,
        (Interior, Point) => Case::InteriorPoint,
        (End, Point) => Case::EndPoint,
        (Interior, Interior) => Case::InteriorInterior,
        (End, Interior) => Case::EndInterior,
        (Interior, End) => Case::InteriorEnd,
        (End, End) => Case::EndEnd,
    }
}

// ---- primitives as segments ---------------------------------------------------------------

/// Number of segments: 1 for a point, a segment or a one-point polyline, n − 1 for n ≥ 2
/// points, 0 for an empty polyline.
fn segment_count(p: &Primitive) -> usize {
    match p {
        Primitive::Point(_) | Primitive::Segment(..) => 1,
        Primitive::Polyline(v) if v.len() >= 2 => v.len() - 1,
        Primitive::Polyline(v) => v.len(),
    }
}

/// Segment i as (start, end).
fn segment(p: &Primitive, i: usize) -> Option<(Vec3, Vec3)> {
    let (v0, v1) = vertices(p, i)?;
    Some((vertex(p, v0)?, vertex(p, v1)?))
}

/// The vertex numbers of segment i's start and end.
fn vertices(p: &Primitive, i: usize) -> Option<(usize, usize)> {
    let single = match p {
        Primitive::Point(_) => true,
        Primitive::Segment(..) => return (i == 0).then_some((0, 1)),
        Primitive::Polyline(v) => v.len() == 1,
    };
    if single {
        (i == 0).then_some((0, 0))
    } else {
        (i < segment_count(p)).then_some((i, i + 1))
    }
}

fn vertex(p: &Primitive, k: usize) -> Option<Vec3> {
    match (p, k) {
        (Primitive::Point(x), 0) | (Primitive::Segment(x, _), 0) => Some(*x),
        (Primitive::Segment(_, y), 1) => Some(*y),
        (Primitive::Polyline(v), _) => v.get(k).copied(),
        _ => None,
    }
}

fn primitive_in_range(p: &Primitive) -> bool {
    match p {
        Primitive::Point(x) => in_range(*x),
        Primitive::Segment(x, y) => in_range(*x) && in_range(*y),
        Primitive::Polyline(v) => v.iter().all(|&x| in_range(x)),
    }
}

// ---- [f64; 3] arithmetic --------------------------------------------------------------------

/// Finite and within MAX_COORD (false for NaN, since every comparison with it is false).
fn in_range(p: Vec3) -> bool {
    p.iter().all(|x| x.abs() <= MAX_COORD)
}

fn finite(p: Vec3) -> bool {
    p.iter().all(|x| x.is_finite())
}

/// Clamp to [0, 1]; NaN stays NaN (and ends as `Invalid`), constant bounds cannot panic.
fn clamp01(x: f64) -> f64 {
    x.clamp(0.0, 1.0)
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn neg(a: Vec3) -> Vec3 {
    [-a[0], -a[1], -a[2]]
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

fn norm2(a: Vec3) -> f64 {
    dot(a, a)
}

fn norm(a: Vec3) -> f64 {
    norm2(a).sqrt()
}
