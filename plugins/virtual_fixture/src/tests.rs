//! Tests against a fake chain built from host-owned buffers, the way the host hands them
//! over: frames `world` and `gripper`, three joints, and one of three gripper kinematics
//! (a point robot, a pure rotation about the gripper's origin, a small RRP arm).

use super::*;
use fulcrum_plugin_api::abi::{
    AbiStr, ChainInfoRaw, CoordDesc, ErrorBuffer, FrameDesc, MatMutRaw, MatRefRaw, ParamValue,
    TaskRowsRaw, TaskShapeRaw, TaskVTable, TickInputRaw, KIND_TASK, MOTION_ANGULAR, MOTION_LINEAR,
    PARAM_BOOL, PARAM_FRAME, PARAM_INTEGER, PARAM_NUMBER, PARAM_TEXT, PARAM_VECTOR, STATUS_ERROR,
    STATUS_OK,
};
use fulcrum_plugin_api::{MatMut, Params};

const DT: f64 = 0.01;
const DOF: usize = 3;
const DEG: f64 = core::f64::consts::PI / 180.0;
const FRAME_NAMES: [&str; 2] = ["world", "gripper"];
const JOINT_NAMES: [&str; DOF] = ["j0", "j1", "j2"];

// ---- fake chain ------------------------------------------------------------------------

/// The gripper's world pose and its 6 × dof Jacobian, one `[v; ω]` column per joint.
type Kinematics = fn(&[f64]) -> (Pose, Vec<[f64; 6]>);

fn six(v: Vec3, w: Vec3) -> [f64; 6] {
    [v[0], v[1], v[2], w[0], w[1], w[2]]
}

/// Gripper at position q, never rotating: J = [I; 0].
fn point_robot(q: &[f64]) -> (Pose, Vec<[f64; 6]>) {
    let mut pose = Pose::IDENTITY;
    pose.translation = [q[0], q[1], q[2]];
    let cols = (0..DOF)
        .map(|c| {
            let mut v = [0.0; 3];
            v[c] = 1.0;
            six(v, [0.0; 3])
        })
        .collect();
    (pose, cols)
}

/// Gripper at the world origin, rotated by Rz(q₂), spinning about world axis c at unit
/// rate per joint c: J = [0; I]. Only the instantaneous Jacobian is meaningful.
fn spinner(q: &[f64]) -> (Pose, Vec<[f64; 6]>) {
    let pose = Pose {
        rotation: geom::rot_z(q[2]),
        translation: [0.0; 3],
    };
    let cols = (0..DOF)
        .map(|c| {
            let mut w = [0.0; 3];
            w[c] = 1.0;
            six([0.0; 3], w)
        })
        .collect();
    (pose, cols)
}

/// An RRP arm: yaw q₀ about world z, pitch q₁ about the yawed y, then a slide along the
/// rotated x to 0.2 m + q₂, from a shoulder at (0, 0, 0.3) m. The gripper frame has the
/// arm's rotation R = Rz(q₀) Ry(q₁), so points offset in it swing with q₀ and q₁.
fn arm(q: &[f64]) -> (Pose, Vec<[f64; 6]>) {
    let shoulder = [0.0, 0.0, 0.3];
    let rz = geom::rot_z(q[0]);
    let r = geom::mul(&rz, &geom::rot_y(q[1]));
    let reach = geom::mul_vec(&r, &[0.2 + q[2], 0.0, 0.0]);
    let w0 = [0.0, 0.0, 1.0];
    let w1 = geom::mul_vec(&rz, &[0.0, 1.0, 0.0]);
    let cols = vec![
        six(geom::cross(&w0, &reach), w0),
        six(geom::cross(&w1, &reach), w1),
        six(geom::col(&r, 0), [0.0; 3]),
    ];
    let pose = Pose {
        rotation: r,
        translation: geom::add(&shoulder, &reach),
    };
    (pose, cols)
}

/// Host-owned chain description (`world`, `gripper`; three joints).
struct Chain {
    joints: Vec<CoordDesc>,
    robots: Vec<AbiStr>,
    frames: Vec<FrameDesc>,
}

impl Chain {
    fn new() -> Self {
        Chain {
            joints: JOINT_NAMES
                .iter()
                .enumerate()
                .map(|(i, n)| CoordDesc {
                    name: AbiStr::from_static(n),
                    motion: if i == 2 {
                        MOTION_LINEAR
                    } else {
                        MOTION_ANGULAR
                    },
                    _reserved: 0,
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                    max_speed: f64::INFINITY,
                })
                .collect(),
            robots: vec![AbiStr::from_static("fake"); DOF],
            frames: FRAME_NAMES
                .iter()
                .map(|n| FrameDesc {
                    name: AbiStr::from_static(n),
                })
                .collect(),
        }
    }
    fn raw(&self) -> ChainInfoRaw {
        ChainInfoRaw {
            dof: DOF,
            dt: DT,
            joints: self.joints.as_ptr(),
            n_actuators: 0,
            actuators: core::ptr::null(),
            n_frames: self.frames.len(),
            frames: self.frames.as_ptr(),
            joint_robots: self.robots.as_ptr(),
            actuator_robots: core::ptr::null(),
            start: core::ptr::null(),
        }
    }
}

/// Host-owned tick input: world (identity, zero Jacobian) and the gripper.
struct Tick {
    q: Vec<f64>,
    poses: Vec<f64>,
    jacobians: Vec<f64>,
}

impl Tick {
    fn new(kin: Kinematics, q: &[f64]) -> Self {
        let (pose, cols) = kin(q);
        let mut poses = vec![0.0; 32];
        Pose::IDENTITY.write_column_major(&mut poses[..16]);
        pose.write_column_major(&mut poses[16..]);
        // Frame blocks of 6 × dof, column stride 6; the world's block stays zero.
        let mut jacobians = vec![0.0; 2 * 6 * DOF];
        for (c, col) in cols.iter().enumerate() {
            jacobians[6 * DOF + 6 * c..6 * DOF + 6 * c + 6].copy_from_slice(col);
        }
        Tick {
            q: q.to_vec(),
            poses,
            jacobians,
        }
    }
    fn raw(&self) -> TickInputRaw {
        TickInputRaw {
            t: 0.0,
            dt: DT,
            tick: 0,
            q: self.q.as_ptr(),
            dof: DOF,
            n_frames: 2,
            poses: self.poses.as_ptr(),
            jacobians: self.jacobians.as_ptr(),
            actuators: core::ptr::null(),
            n_actuators: 0,
            actuator_jacobian: MatRefRaw {
                ptr: core::ptr::null(),
                rows: 0,
                cols: DOF,
                col_stride: 0,
            },
            operator: fulcrum_plugin_api::abi::OperatorRaw::from_input(
                &fulcrum_plugin_api::OperatorInput::silent(),
            ),
        }
    }
}

// ---- parameters ------------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Val {
    N(f64),
    I(i64),
    T(&'static str),
    V(Vec<f64>),
}

/// Validated parameter values as the host would pass them: declaration order, the
/// declared default unless overridden. The Vecs own what the `ParamValue`s point into.
struct ParamSet {
    _vectors: Vec<Vec<f64>>,
    values: Vec<ParamValue>,
}

fn param_set(overrides: &[(&str, Val)]) -> ParamSet {
    for (name, _) in overrides {
        assert!(
            VirtualFixture::PARAMS
                .iter()
                .any(|d| unsafe { d.name.as_str() }.unwrap() == *name),
            "test bug: no parameter `{name}`"
        );
    }
    let mut vectors = Vec::new();
    let mut values = Vec::new();
    for d in VirtualFixture::PARAMS {
        let name = unsafe { d.name.as_str() }.unwrap();
        let given = overrides.iter().find(|(n, _)| *n == name).map(|(_, v)| v);
        let mut value = ParamValue {
            number: 0.0,
            text: AbiStr::EMPTY,
            vector: core::ptr::null(),
            vector_len: 0,
        };
        match (d.ty, given) {
            (PARAM_NUMBER, Some(Val::N(x))) => value.number = *x,
            (PARAM_INTEGER, Some(Val::I(i))) => value.number = *i as f64,
            (PARAM_TEXT, Some(Val::T(s))) => value.text = AbiStr::from_static(s),
            // The host resolves a frame's name to its index before create.
            (PARAM_FRAME, given) => {
                let name = match given {
                    Some(Val::T(s)) => *s,
                    None => unsafe { d.default_text.as_str() }.unwrap(),
                    Some(v) => panic!("test bug: frame `{name}` given {v:?}"),
                };
                let index = FRAME_NAMES.iter().position(|f| *f == name);
                value.number =
                    index.unwrap_or_else(|| panic!("test bug: unknown frame `{name}`")) as f64;
                value.text = AbiStr::from_static(FRAME_NAMES[value.number as usize]);
            }
            (PARAM_VECTOR, Some(Val::V(v))) => {
                // The heap buffer does not move when the Vec is moved into `vectors`.
                value.vector = v.as_ptr();
                value.vector_len = v.len();
                vectors.push(v.clone());
                value.vector = vectors.last().unwrap().as_ptr();
            }
            (PARAM_NUMBER | PARAM_INTEGER | PARAM_BOOL, None) => value.number = d.default_number,
            (PARAM_TEXT, None) => value.text = d.default_text,
            (PARAM_VECTOR, None) => {
                value.vector = d.default_vector;
                value.vector_len = d.default_vector_len;
            }
            (ty, v) => panic!("test bug: `{name}` (type {ty}) given {v:?}"),
        }
        values.push(value);
    }
    ParamSet {
        _vectors: vectors,
        values,
    }
}

fn create(overrides: &[(&str, Val)]) -> Result<VirtualFixture, PluginError> {
    let set = param_set(overrides);
    // SAFETY: `set` owns or statically borrows everything the values point to.
    let params = unsafe { Params::new(VirtualFixture::PARAMS, &set.values) };
    VirtualFixture::create(&params)
}

fn setup(task: &mut VirtualFixture) -> Result<TaskShape, PluginError> {
    let chain = Chain::new();
    let raw = chain.raw();
    // SAFETY: `chain` outlives the view.
    let view = unsafe { ChainView::from_raw(&raw) };
    task.setup(&view)
}

fn fixture(overrides: &[(&str, Val)]) -> VirtualFixture {
    let mut task = create(overrides).expect("create");
    let shape = setup(&mut task).expect("setup");
    assert_eq!(
        shape.inequality_rows,
        task.n_points() * task.rows_per_point()
    );
    assert_eq!(shape.objective_rows, 0);
    assert!(shape.cone_dims.is_empty() && !shape.bounds);
    task
}

fn v3(x: f64, y: f64, z: f64) -> Val {
    Val::V(vec![x, y, z])
}

// ---- running a tick --------------------------------------------------------------------

/// One tick's rows: G (rows × dof), h, and the `min_distance` output.
struct Out {
    g: Vec<Vec<f64>>,
    h: Vec<f64>,
    min_distance: f64,
}

impl Out {
    /// The boundary value d behind row r, recovered from h = −gain d / ΔT.
    fn d(&self, r: usize, gain: f64) -> f64 {
        -self.h[r] * DT / gain
    }
    fn all_finite(&self) -> bool {
        self.min_distance.is_finite()
            && self.h.iter().all(|x| x.is_finite())
            && self.g.iter().flatten().all(|x| x.is_finite())
    }
}

fn run(task: &mut VirtualFixture, kin: Kinematics, q: &[f64]) -> Out {
    let tick = Tick::new(kin, q);
    let raw = tick.raw();
    // SAFETY: `tick` outlives the view.
    let view = unsafe { TickView::from_raw(&raw) };
    let n = task.n_points() * task.rows_per_point();
    let mut g = vec![0.0; n * DOF];
    let mut h = vec![0.0; n];
    let mut outputs = vec![f64::NAN; 1];
    let (mut lower, mut upper) = (vec![f64::NEG_INFINITY; DOF], vec![f64::INFINITY; DOF]);
    let mut rows = TaskRows {
        a: MatMut::from_slice(&mut [], 0, DOF),
        b: &mut [],
        w: &mut [],
        g: MatMut::from_slice(&mut g, n, DOF),
        h: &mut h,
        c: MatMut::from_slice(&mut [], 0, DOF),
        d: &mut [],
        outputs: &mut outputs,
        lower: &mut lower,
        upper: &mut upper,
    };
    task.update(&view, &mut rows).expect("update");
    assert!(lower.iter().all(|x| *x == f64::NEG_INFINITY));
    assert!(upper.iter().all(|x| *x == f64::INFINITY));
    Out {
        // Column-major n × dof back into rows.
        g: (0..n)
            .map(|r| (0..DOF).map(|c| g[r + c * n]).collect())
            .collect(),
        h,
        min_distance: outputs[0],
    }
}

fn assert_close(actual: f64, expected: f64, tol: f64, what: &str) {
    assert!(
        (actual - expected).abs() <= tol,
        "{what}: {actual} vs expected {expected} (tol {tol})"
    );
}

fn assert_row(out: &Out, r: usize, g: [f64; 3], h: f64) {
    for (c, gc) in g.iter().enumerate() {
        assert_close(out.g[r][c], *gc, 1e-12, &format!("G[{r}][{c}]"));
    }
    assert_close(out.h[r], h, 1e-9, &format!("h[{r}]"));
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// xorshift64*: reproducible pseudo-random numbers without a dependency.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
    fn vec3(&mut self, lo: f64, hi: f64) -> [f64; 3] {
        [
            self.uniform(lo, hi),
            self.uniform(lo, hi),
            self.uniform(lo, hi),
        ]
    }
}

// ---- rows of each shape, by hand -------------------------------------------------------

#[test]
fn plane_rows_inside_on_outside() {
    // Normal (0, 0, 2) is normalised to +z; the boundary is z = 0.1 + 0.01 m.
    let gain = 0.5;
    let mut t = fixture(&[
        ("shape", Val::T("plane")),
        ("normal", v3(0.0, 0.0, 2.0)),
        ("origin", v3(0.0, 0.0, 0.1)),
        ("margin", Val::N(0.01)),
        ("gain", Val::N(gain)),
    ]);
    assert_eq!(t.n_points() * t.rows_per_point(), 1);
    assert_eq!(setup(&mut t).unwrap().outputs, ["min_distance".to_string()]);

    // Inside: d = 0.2 − 0.11 = 0.09 m, h = −0.5 · 0.09 / 0.01 = −4.5 m/s.
    let o = run(&mut t, point_robot, &[0.3, -0.2, 0.2]);
    assert_row(&o, 0, [0.0, 0.0, 1.0], -4.5);
    assert_close(o.min_distance, 0.09, 1e-15, "min_distance");
    // ṡ = 0 obeys the row when inside.
    assert!(0.0 >= o.h[0]);

    // On the boundary: h = 0, so the point may not move outward at all.
    let o = run(&mut t, point_robot, &[0.3, -0.2, 0.11]);
    assert_row(&o, 0, [0.0, 0.0, 1.0], 0.0);

    // Outside by 0.06 m: h = +3 m/s pushes it back up.
    let o = run(&mut t, point_robot, &[0.3, -0.2, 0.05]);
    assert_row(&o, 0, [0.0, 0.0, 1.0], 3.0);
    assert_close(o.min_distance, -0.06, 1e-15, "min_distance");

    // A slanted plane through the origin: n = (1, 1, 0)/√2, d = 0.4/√2.
    let mut t = fixture(&[("shape", Val::T("plane")), ("normal", v3(1.0, 1.0, 0.0))]);
    let s = 0.5f64.sqrt();
    let o = run(&mut t, point_robot, &[0.1, 0.3, 5.0]);
    assert_row(&o, 0, [s, s, 0.0], -0.4 * s / DT);
}

#[test]
fn cylinder_rows_inside_on_axis_and_between_polygon_and_circle() {
    // Axis z: e1 = x, e2 = y, so facets 0..4 face +x, +y, −x, −y and their inward
    // normals are −x, −y, +x, +y. Inscribed square of the 12 mm circle: apothem
    // 12 mm · cos 45° = 8.485 mm.
    let r = 0.012;
    let a = r * (45.0 * DEG).cos();
    let mut t = fixture(&[
        ("shape", Val::T("cylinder")),
        ("origin", v3(0.0, 0.0, -0.2)),
        ("radius", Val::N(r)),
        ("facets", Val::I(4)),
    ]);
    assert_eq!(t.rows_per_point(), 4);
    let normals = [
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ];

    // On the axis (where a single tangent plane would be undefined): every facet is at
    // the apothem, all rows finite.
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.3]);
    assert!(o.all_finite());
    for (k, n) in normals.iter().enumerate() {
        assert_row(&o, k, *n, -a / DT);
    }
    assert_close(o.min_distance, a, 1e-15, "min_distance on the axis");

    // 10 mm off the axis along +x: inside the circle but outside the inscribed square,
    // so facet 0 pushes back (conservative), the opposite facet has room a + 10 mm.
    let o = run(&mut t, point_robot, &[0.01, 0.0, 0.0]);
    assert_row(&o, 0, normals[0], -(a - 0.01) / DT);
    assert!(o.h[0] > 0.0);
    assert_row(&o, 1, normals[1], -a / DT);
    assert_row(&o, 2, normals[2], -(a + 0.01) / DT);
    assert_row(&o, 3, normals[3], -a / DT);
    assert_close(o.min_distance, a - 0.01, 1e-15, "min_distance");

    // On facet 0's plane: h = 0.
    let o = run(&mut t, point_robot, &[a, 0.0, 0.0]);
    assert_close(o.h[0], 0.0, 1e-12, "h on the facet");

    // A margin shrinks the circle first: apothem (12 − 2) mm · cos 45°.
    let mut t = fixture(&[
        ("shape", Val::T("cylinder")),
        ("radius", Val::N(r)),
        ("margin", Val::N(0.002)),
        ("facets", Val::I(4)),
    ]);
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.0]);
    assert_close(o.min_distance, 0.010 * (45.0 * DEG).cos(), 1e-15, "margin");

    // A tilted axis (0, 1, 1)/√2 through (0.1, 0, 0): e1 = x, e2 = axis × x =
    // (0, 1, −1)/√2. A point 3 mm along e2 from the axis is 3 mm closer to facet 1.
    let s = 0.5f64.sqrt();
    let mut t = fixture(&[
        ("shape", Val::T("cylinder")),
        ("origin", v3(0.1, 0.0, 0.0)),
        ("axis", v3(0.0, 1.0, 1.0)),
        ("radius", Val::N(r)),
        ("facets", Val::I(4)),
    ]);
    let q = [0.1, 0.003 * s + 0.5 * s, -0.003 * s + 0.5 * s];
    let o = run(&mut t, point_robot, &q);
    assert_row(&o, 0, [-1.0, 0.0, 0.0], -a / DT);
    assert_row(&o, 1, [0.0, -s, s], -(a - 0.003) / DT);
    assert_row(&o, 3, [0.0, s, -s], -(a + 0.003) / DT);
}

#[test]
fn cone_rows_inside_apex_and_outside() {
    // 45° cone along z from the origin, 4 facets: tan β = tan 45° · cos 45°, so
    // sin β = 1/√3, cos β = √(2/3); facet k's inward normal is (−√(2/3) u_k, 1/√3).
    let (sb, cb) = (1.0 / 3f64.sqrt(), (2.0f64 / 3.0).sqrt());
    let mut t = fixture(&[
        ("shape", Val::T("cone")),
        ("half_angle", Val::N(45.0 * DEG)),
        ("facets", Val::I(4)),
    ]);
    let normals = [[-cb, 0.0, sb], [0.0, -cb, sb], [cb, 0.0, sb], [0.0, cb, sb]];

    // On the axis 0.1 m up: 0.1 sin β from every facet.
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.1]);
    for (k, n) in normals.iter().enumerate() {
        assert_row(&o, k, *n, -0.1 * sb / DT);
    }
    assert_close(o.min_distance, 0.1 * sb, 1e-15, "min_distance");

    // At the apex: on every facet, h = 0, finite normals.
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.0]);
    assert!(o.all_finite());
    for (k, n) in normals.iter().enumerate() {
        assert_row(&o, k, *n, 0.0);
    }

    // On the true 45° surface at (0.1, 0, 0.1): outside the inscribed pyramid's facet 0
    // by 0.1 (√(2/3) − 1/√3) = 23.9 mm, so it is pushed back.
    let o = run(&mut t, point_robot, &[0.1, 0.0, 0.1]);
    assert_row(&o, 0, normals[0], 0.1 * (cb - sb) / DT);
    assert!(o.h[0] > 0.0);

    // Behind the apex: outside every facet.
    let o = run(&mut t, point_robot, &[0.0, 0.0, -0.1]);
    for k in 0..4 {
        assert_close(o.h[k], 0.1 * sb / DT, 1e-9, "behind the apex");
    }

    // A margin of 10 mm moves the apex up by 10 mm / sin 45°; the facet offset is that
    // times sin β.
    let mut t = fixture(&[
        ("shape", Val::T("cone")),
        ("half_angle", Val::N(45.0 * DEG)),
        ("facets", Val::I(4)),
        ("margin", Val::N(0.01)),
    ]);
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.1]);
    let shift = 0.01 / (45.0 * DEG).sin();
    assert_close(o.min_distance, (0.1 - shift) * sb, 1e-15, "margin");
}

#[test]
fn sphere_rows_outside_inside_and_at_the_centre() {
    // Forbidden ball of 50 mm + 5 mm margin about (0, 0, 0).
    let mut t = fixture(&[
        ("shape", Val::T("sphere")),
        ("radius", Val::N(0.05)),
        ("margin", Val::N(0.005)),
    ]);
    assert_eq!(t.rows_per_point(), 1);

    // Outside (allowed): tangent plane at the closest point, d = 0.1 − 0.055.
    let o = run(&mut t, point_robot, &[0.1, 0.0, 0.0]);
    assert_row(&o, 0, [1.0, 0.0, 0.0], -0.045 / DT);
    // Inside at ρ = 50 mm along (0.6, 0.8, 0): 5 mm too deep, pushed out radially.
    let o = run(&mut t, point_robot, &[0.03, 0.04, 0.0]);
    assert_row(&o, 0, [0.6, 0.8, 0.0], 0.005 / DT);
    assert_close(o.min_distance, -0.005, 1e-15, "min_distance");
    // On the boundary.
    let o = run(&mut t, point_robot, &[0.0, -0.055, 0.0]);
    assert_row(&o, 0, [0.0, -1.0, 0.0], 0.0);
    // At the centre the direction is undefined: the fallback +z is used, all finite.
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.0]);
    assert!(o.all_finite());
    assert_row(&o, 0, [0.0, 0.0, 1.0], 0.055 / DT);
}

#[test]
fn lever_arm_of_a_point_offset_in_a_rotating_frame() {
    // The gripper spins about world axis c for joint c at its origin; a point 0.1 m
    // along the gripper's x moves with ω × (p − p_F).
    let plane = |normal: Val| {
        fixture(&[
            ("shape", Val::T("plane")),
            ("normal", normal),
            ("point", v3(0.1, 0.0, 0.0)),
        ])
    };
    // Unrotated: p = (0.1, 0, 0); ∂p/∂ṡ = (0, (0, 0, −0.1), (0, 0.1, 0)).
    let o = run(&mut plane(v3(0.0, 1.0, 0.0)), spinner, &[0.0, 0.0, 0.0]);
    assert_row(&o, 0, [0.0, 0.0, 0.1], 0.0);
    let o = run(&mut plane(v3(0.0, 0.0, 1.0)), spinner, &[0.0, 0.0, 0.0]);
    assert_row(&o, 0, [0.0, -0.1, 0.0], 0.0);
    // Gripper rotated 90° about z: p = (0, 0.1, 0), so ∂p_x/∂ṡ = (0, 0, −0.1) and the
    // plane y = 0 is 0.1 m away.
    let o = run(
        &mut plane(v3(1.0, 0.0, 0.0)),
        spinner,
        &[0.0, 0.0, 90.0 * DEG],
    );
    assert_row(&o, 0, [0.0, 0.0, -0.1], 0.0);
    let o = run(
        &mut plane(v3(0.0, 1.0, 0.0)),
        spinner,
        &[0.0, 0.0, 90.0 * DEG],
    );
    assert_row(&o, 0, [0.0, 0.0, 0.0], -0.1 / DT);
}

// ---- segments and Jacobians --------------------------------------------------------------

/// World position of `local` (gripper frame) on the arm at q.
fn arm_point(q: &[f64], local: &Vec3) -> Vec3 {
    arm(q).0.transform_point(*local)
}

#[test]
fn segment_samples_and_their_jacobians_match_finite_differences() {
    let a = [0.01, 0.02, 0.03];
    let b = [-0.05, 0.01, -0.08];
    let samples = 4;
    let q = [0.3, -0.4, 0.05];
    // Three planes through the world origin with normals x, y, z: row i of the plane
    // with normal e_j is (e_j · p_i, e_j · J_{p_i}), so together they read out every
    // sample's position and Jacobian.
    let mut pos = vec![[0.0; 3]; samples];
    let mut jac = vec![[[0.0; DOF]; 3]; samples];
    for axis in 0..3 {
        let mut n = vec![0.0; 3];
        n[axis] = 1.0;
        let mut t = fixture(&[
            ("shape", Val::T("plane")),
            ("normal", Val::V(n)),
            ("point", Val::V(a.to_vec())),
            ("segment_to", Val::V(b.to_vec())),
            ("samples", Val::I(samples as i64)),
        ]);
        assert_eq!(t.n_points(), samples);
        let o = run(&mut t, arm, &q);
        for i in 0..samples {
            pos[i][axis] = o.d(i, 1.0);
            jac[i][axis].copy_from_slice(&o.g[i]);
        }
    }
    let eps = 1e-6;
    for i in 0..samples {
        // Evenly spaced from `point` (i = 0) to `segment_to` (i = 3), in the gripper frame.
        let s = i as f64 / (samples - 1) as f64;
        let local = geom::add(&a, &geom::scale(&geom::sub(&b, &a), s));
        let expected = arm_point(&q, &local);
        for j in 0..3 {
            assert_close(pos[i][j], expected[j], 1e-12, &format!("p[{i}][{j}]"));
        }
        // Central differences: truncation ~ε² · |∂³p| ≈ 1e-13, round-off ~1e-16/ε.
        for c in 0..DOF {
            let (mut qp, mut qm) = (q, q);
            qp[c] += eps;
            qm[c] -= eps;
            let fd = geom::scale(
                &geom::sub(&arm_point(&qp, &local), &arm_point(&qm, &local)),
                0.5 / eps,
            );
            for j in 0..3 {
                assert_close(jac[i][j][c], fd[j], 1e-8, &format!("J[{i}][{j}][{c}]"));
            }
        }
    }
}

#[test]
fn without_segment_to_only_the_point_is_constrained() {
    let t = fixture(&[
        ("shape", Val::T("cylinder")),
        ("radius", Val::N(0.01)),
        ("samples", Val::I(5)),
    ]);
    assert_eq!(t.n_points(), 1);
    assert_eq!(t.rows_per_point(), 8);
    let t = fixture(&[
        ("shape", Val::T("cylinder")),
        ("radius", Val::N(0.01)),
        ("segment_to", v3(0.0, 0.0, -0.06)),
        ("samples", Val::I(5)),
    ]);
    assert_eq!(t.n_points(), 5);
    assert_eq!(t.n_points() * t.rows_per_point(), 40);
}

// ---- linearization -----------------------------------------------------------------------

/// Fixtures placed around the arm's gripper at q = (0.3, −0.4, 0.05) (near (0.22, 0.07,
/// 0.40) m), constraining a 2-point segment offset in the gripper frame.
fn arm_fixtures() -> Vec<(&'static str, VirtualFixture)> {
    let seg = [
        ("point", v3(0.01, 0.02, 0.03)),
        ("segment_to", v3(-0.04, 0.0, -0.05)),
    ];
    let with = |extra: &[(&str, Val)]| {
        let mut all: Vec<(&str, Val)> = seg.to_vec();
        all.extend_from_slice(extra);
        fixture(&all)
    };
    vec![
        (
            "plane",
            with(&[
                ("shape", Val::T("plane")),
                ("normal", v3(1.0, -2.0, 0.5)),
                ("origin", v3(0.1, 0.1, 0.1)),
            ]),
        ),
        (
            "cylinder",
            with(&[
                ("shape", Val::T("cylinder")),
                ("origin", v3(0.22, 0.07, 0.0)),
                ("axis", v3(0.1, 0.2, 1.0)),
                ("radius", Val::N(0.05)),
                ("margin", Val::N(0.003)),
            ]),
        ),
        (
            "cone",
            with(&[
                ("shape", Val::T("cone")),
                ("origin", v3(0.2, 0.05, 0.2)),
                ("half_angle", Val::N(30.0 * DEG)),
                ("facets", Val::I(6)),
            ]),
        ),
        (
            "sphere",
            with(&[
                ("shape", Val::T("sphere")),
                ("origin", v3(0.1, 0.2, 0.3)),
                ("radius", Val::N(0.05)),
            ]),
        ),
    ]
}

#[test]
fn linearization_is_first_order_exact() {
    // For each row, d(q + ṡΔT) − d(q) − G ṡ ΔT is the neglected second-order term,
    // bounded by ½ |∂²d/∂q²| |ṡΔT|². Here ∂²p/∂q² ≲ 0.5 m (the arm's 0.2–0.3 m lever
    // arms, and the slide turning with the yaw and pitch), and the sphere adds its
    // curvature |J_p|²/ρ ≲ 1.1² / 0.17 m ≈ 7 per m (the slide moves the point at 1 m/m).
    // Since ṡ is random rather than worst-case, the tolerance is 1 · |ṡΔT|² for the
    // linear shapes (observed ≤ 0.46) and 4 · |ṡΔT|² for the sphere (observed ≤ 2.3),
    // |ṡΔT| ≲ 9 mrad or mm; and shrinking the step tenfold must shrink the error a
    // hundredfold (to within 2 %).
    let q0 = [0.3, -0.4, 0.05];
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for (name, mut t) in arm_fixtures() {
        let o0 = run(&mut t, arm, &q0);
        let n = o0.h.len();
        let (mut sum_first_order, mut sum_err) = (0.0, 0.0);
        let k = if name == "sphere" { 4.0 } else { 1.0 };
        for trial in 0..20 {
            let sdot = rng.vec3(-0.5, 0.5);
            let mut max_err = [0.0f64; 2];
            for (m, scale) in [1.0, 0.1].iter().enumerate() {
                let step: Vec<f64> = sdot.iter().map(|s| s * scale * DT).collect();
                let q1: Vec<f64> = q0.iter().zip(&step).map(|(q, d)| q + d).collect();
                let o1 = run(&mut t, arm, &q1);
                let step2 = dot(&step, &step);
                let mut first_order = 0.0f64;
                for r in 0..n {
                    let predicted = dot(&o0.g[r], &step);
                    let actual = o1.d(r, 1.0) - o0.d(r, 1.0);
                    let err = (actual - predicted).abs();
                    assert!(
                        err <= k * step2,
                        "{name} trial {trial} row {r}: error {err:e} > {:e}",
                        k * step2
                    );
                    max_err[m] = max_err[m].max(err);
                    first_order = first_order.max(predicted.abs());
                }
                sum_first_order += first_order;
                sum_err += max_err[m];
            }
            if max_err[0] > 1e-12 {
                assert!(
                    max_err[1] <= 0.02 * max_err[0],
                    "{name} trial {trial}: error {:e} → {:e} is not second order",
                    max_err[0],
                    max_err[1]
                );
            }
        }
        // Not vacuous: over the trials the first-order change dominates the error.
        assert!(
            sum_first_order > 50.0 * sum_err,
            "{name}: first order {sum_first_order:e} vs error {sum_err:e}"
        );
    }
}

// ---- feasibility -------------------------------------------------------------------------

/// The largest fraction α ∈ [0, 1] of `desired` that obeys every row (ṡ = 0 does when
/// the point is feasible, since then h ≤ 0): a hand solve of the tiny problem.
fn scale_into_rows(o: &Out, desired: &[f64; 3]) -> [f64; 3] {
    let mut alpha = 1.0f64;
    for (g, h) in o.g.iter().zip(&o.h) {
        let gv = dot(g, desired);
        if gv < *h {
            assert!(*h <= 0.0 && gv < 0.0, "start must be feasible");
            alpha = alpha.min(h / gv);
        }
    }
    let sdot = geom::scale(desired, alpha);
    for (g, h) in o.g.iter().zip(&o.h) {
        assert!(dot(g, &sdot) >= h - 1e-12);
    }
    sdot
}

#[test]
fn a_point_obeying_the_rows_stays_feasible_and_the_fixture_binds() {
    // A point robot is driven at the boundary; each tick takes the largest feasible part
    // of the command. For a point robot the rows are exact (linear shapes) or
    // conservative (the sphere's tangent plane), so the point never leaves the allowed
    // region, and with gain 1 it reaches the boundary exactly.
    let cases: Vec<(VirtualFixture, [f64; 3], [f64; 3])> = vec![
        (
            fixture(&[("shape", Val::T("plane")), ("normal", v3(0.0, 1.0, 1.0))]),
            [0.0, 0.02, 0.02],
            [0.05, -0.3, 0.1],
        ),
        (
            fixture(&[
                ("shape", Val::T("cylinder")),
                ("radius", Val::N(0.012)),
                ("margin", Val::N(0.001)),
            ]),
            [0.0, 0.0, 0.0],
            [0.3, 0.1, 0.5],
        ),
        (
            fixture(&[
                ("shape", Val::T("cone")),
                ("half_angle", Val::N(20.0 * DEG)),
                ("gain", Val::N(0.5)),
            ]),
            [0.0, 0.0, 0.05],
            [0.2, -0.1, -0.5],
        ),
        (
            fixture(&[("shape", Val::T("sphere")), ("radius", Val::N(0.05))]),
            [0.2, 0.0, 0.0],
            [-0.5, 0.01, 0.0],
        ),
    ];
    for (mut t, start, desired) in cases {
        let mut q = start;
        let mut last = f64::NAN;
        for _ in 0..200 {
            let o = run(&mut t, point_robot, &q);
            assert!(
                o.min_distance >= -1e-12,
                "left the region: {}",
                o.min_distance
            );
            last = o.min_distance;
            let sdot = scale_into_rows(&o, &desired);
            q = geom::add(&q, &geom::scale(&sdot, DT));
        }
        // Binding: the point has come to rest on the (moved, polygonal) boundary.
        assert!(last.abs() < 1e-9, "not binding: {last}");
    }
}

#[test]
fn a_point_outside_is_pushed_back() {
    // Plane and sphere: one row with h > 0; its minimum-norm solution ṡ = g h / |g|²
    // puts the point back on the boundary in one tick when gain = 1.
    for (mut t, q) in [
        (
            fixture(&[("shape", Val::T("plane")), ("normal", v3(0.0, 0.0, 1.0))]),
            [0.1, 0.2, -0.03],
        ),
        (
            fixture(&[("shape", Val::T("sphere")), ("radius", Val::N(0.05))]),
            [0.01, -0.02, 0.03],
        ),
    ] {
        let o = run(&mut t, point_robot, &q);
        assert!(o.h[0] > 0.0 && o.min_distance < 0.0);
        let g = &o.g[0];
        let sdot = geom::scale(&[g[0], g[1], g[2]], o.h[0] / dot(g, g));
        let o = run(&mut t, point_robot, &geom::add(&q, &geom::scale(&sdot, DT)));
        assert_close(o.min_distance, 0.0, 1e-12, "back on the boundary");
    }

    // Cylinder: a point 20 mm off a 12 mm channel's axis violates the facets facing it;
    // moving it onto the axis in one tick obeys every row, and it ends inside.
    let mut t = fixture(&[("shape", Val::T("cylinder")), ("radius", Val::N(0.012))]);
    let q = [0.02, 0.001, 0.3];
    let o = run(&mut t, point_robot, &q);
    let violated: Vec<usize> = (0..8).filter(|&k| o.h[k] > 0.0).collect();
    assert!(!violated.is_empty() && violated.len() < 8, "{violated:?}");
    assert!(violated.contains(&0), "the +x facet must push back");
    let sdot = [-q[0] / DT, -q[1] / DT, 0.0];
    for (g, h) in o.g.iter().zip(&o.h) {
        assert!(dot(g, &sdot) >= h - 1e-9);
    }
    let o = run(&mut t, point_robot, &[0.0, 0.0, 0.3]);
    assert!(o.min_distance > 0.0);
}

#[test]
fn polygons_are_inscribed_so_conservative() {
    // Inside the (margin-shrunk) smooth surface the polygonal distance is at most the
    // exact one, and for the cylinder at most R′(1 − cos(π/n)) less; outside it, the
    // polygonal distance is negative as well.
    let mut rng = Rng(42);
    let (r, m, n) = (0.012, 0.001, 8);
    let mut cyl = fixture(&[
        ("shape", Val::T("cylinder")),
        ("radius", Val::N(r)),
        ("margin", Val::N(m)),
        ("facets", Val::I(n)),
    ]);
    let r_in = r - m;
    let sag = r_in * (1.0 - (core::f64::consts::PI / n as f64).cos());
    let alpha = 25.0 * DEG;
    let mut cone = fixture(&[
        ("shape", Val::T("cone")),
        ("half_angle", Val::N(alpha)),
        ("margin", Val::N(m)),
        ("facets", Val::I(n)),
    ]);
    let apex = m / alpha.sin();
    for _ in 0..500 {
        let p = rng.vec3(-0.02, 0.02);
        let rho = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let f = run(&mut cyl, point_robot, &p).min_distance;
        let exact = r_in - rho;
        if exact >= 0.0 {
            assert!(
                f <= exact + 1e-15 && f >= exact - sag - 1e-15,
                "{p:?}: {f} vs {exact}"
            );
        } else {
            assert!(f < 0.0, "{p:?}");
        }
        let p = [p[0], p[1], p[2] + 0.02];
        let f = run(&mut cone, point_robot, &p).min_distance;
        let t = p[2] - apex;
        let inside = t > 0.0 && rho <= t * alpha.tan();
        if inside {
            let exact = t * alpha.sin() - rho * alpha.cos();
            assert!(f <= exact + 1e-15, "{p:?}: {f} vs {exact}");
        } else {
            assert!(f <= 0.0, "{p:?}: {f}");
        }
    }
}

// ---- errors ------------------------------------------------------------------------------

fn create_err(overrides: &[(&str, Val)]) -> String {
    match create(overrides) {
        Ok(_) => panic!("{overrides:?} was accepted"),
        Err(e) => e.message,
    }
}

#[test]
fn bad_geometry_is_refused_with_a_reason() {
    let cases: Vec<(Vec<(&str, Val)>, &str)> = vec![
        (
            vec![("shape", Val::T("plane")), ("normal", v3(0.0, 0.0, 0.0))],
            "`normal`",
        ),
        (
            vec![
                ("shape", Val::T("cylinder")),
                ("radius", Val::N(0.01)),
                ("axis", v3(0.0, 0.0, 0.0)),
            ],
            "`axis`",
        ),
        (vec![("shape", Val::T("cylinder"))], "`radius`"),
        (vec![("shape", Val::T("sphere"))], "`radius`"),
        (vec![("shape", Val::T("cone"))], "`half_angle`"),
        (
            vec![
                ("shape", Val::T("cone")),
                ("half_angle", Val::N(core::f64::consts::FRAC_PI_2)),
            ],
            "`half_angle`",
        ),
        (
            vec![
                ("shape", Val::T("cylinder")),
                ("radius", Val::N(0.01)),
                ("margin", Val::N(0.01)),
            ],
            "smaller than `radius`",
        ),
        (
            vec![
                ("shape", Val::T("cylinder")),
                ("radius", Val::N(0.01)),
                ("facets", Val::I(2)),
            ],
            "`facets`",
        ),
        (
            vec![
                ("shape", Val::T("cone")),
                ("half_angle", Val::N(0.3)),
                ("facets", Val::I(361)),
            ],
            "`facets`",
        ),
        (
            vec![
                ("shape", Val::T("plane")),
                ("segment_to", v3(0.0, 0.0, 0.1)),
                ("samples", Val::I(1)),
            ],
            "`samples`",
        ),
        (
            vec![
                ("shape", Val::T("plane")),
                ("segment_to", Val::V(vec![0.0, 0.1])),
            ],
            "`segment_to`",
        ),
        (
            vec![("shape", Val::T("plane")), ("gain", Val::N(1.5))],
            "`gain`",
        ),
        (
            vec![("shape", Val::T("plane")), ("margin", Val::N(-0.001))],
            "`margin`",
        ),
        (
            vec![("shape", Val::T("torus"))],
            "\"torus\" is not one of: plane, cylinder, cone, sphere",
        ),
    ];
    for (params, expected) in cases {
        let msg = create_err(&params);
        assert!(
            msg.contains(expected),
            "{params:?}: `{msg}` lacks `{expected}`"
        );
    }
}

// An unknown frame is refused by the host, at the scene's key, before create (the
// `frame` parameter is a frame parameter): tests/tests/loading.rs.
#[test]
fn a_point_in_the_world_frame_has_zero_rows() {
    // A point in `world` is valid (it cannot move: its rows are zero).
    let mut t = create(&[("shape", Val::T("plane")), ("frame", Val::T("world"))]).unwrap();
    setup(&mut t).unwrap();
    let o = run(&mut t, arm, &[0.1, 0.2, 0.3]);
    assert_row(&o, 0, [0.0; 3], 0.0);
}

#[test]
fn declarations_are_complete() {
    let mut names = Vec::new();
    for d in VirtualFixture::PARAMS {
        let name = unsafe { d.name.as_str() }.unwrap();
        assert!(!unsafe { d.doc.as_str() }.unwrap().is_empty(), "{name}");
        assert!(!names.contains(&name), "duplicate {name}");
        names.push(name);
    }
    for expected in [
        "shape",
        "origin",
        "normal",
        "axis",
        "radius",
        "half_angle",
        "margin",
        "gain",
        "facets",
        "frame",
        "point",
        "segment_to",
        "samples",
    ] {
        assert!(names.contains(&expected), "{expected}");
    }
}

// ---- through the exported C ABI ------------------------------------------------------------

fn error_text(buf: &[u8], err: &ErrorBuffer) -> String {
    String::from_utf8_lossy(&buf[..err.len]).into_owned()
}

#[test]
fn works_through_the_exported_vtable() {
    let desc = &crate::fulcrum_plugin_descriptor;
    assert_eq!(desc.kind, KIND_TASK);
    assert_eq!(unsafe { desc.name.as_str() }.unwrap(), "virtual_fixture");
    assert_eq!(desc.n_params, VirtualFixture::PARAMS.len());
    // SAFETY: a task descriptor's vtable is a TaskVTable (export_task!).
    let vt = unsafe { &*(desc.vtable as *const TaskVTable) };

    let mut buf = vec![0u8; 1024];
    let mut err = ErrorBuffer {
        ptr: buf.as_mut_ptr(),
        cap: buf.len(),
        len: 0,
    };
    let set = param_set(&[
        ("shape", Val::T("sphere")),
        ("radius", Val::N(0.05)),
        ("point", v3(0.0, 0.0, 0.1)),
    ]);
    let mut inst = core::ptr::null_mut();
    let chain = Chain::new();
    let chain_raw = chain.raw();
    unsafe {
        assert_eq!(
            (desc.create)(set.values.as_ptr(), set.values.len(), &mut inst, &mut err),
            STATUS_OK
        );
        let mut shape = TaskShapeRaw::default();
        assert_eq!(
            (vt.setup)(inst, &chain_raw, &mut shape, &mut err),
            STATUS_OK
        );
        assert_eq!((shape.inequality_rows, shape.outputs), (1, 1));
        let mut name = AbiStr::EMPTY;
        assert_eq!((vt.output_name)(inst, 0, &mut name, &mut err), STATUS_OK);
        assert_eq!(name.as_str().unwrap(), "min_distance");

        // Point robot at (0.1, 0, −0.1): the constrained point is at (0.1, 0, 0).
        let tick = Tick::new(point_robot, &[0.1, 0.0, -0.1]);
        let tick_raw = tick.raw();
        assert_eq!((vt.start)(inst, &tick_raw, &mut err), STATUS_OK);
        let (mut g, mut h, mut out) = (vec![0.0; DOF], vec![0.0; 1], vec![0.0; 1]);
        let (mut lo, mut up) = (vec![f64::NEG_INFINITY; DOF], vec![f64::INFINITY; DOF]);
        let empty = |cols| MatMutRaw {
            ptr: core::ptr::null_mut(),
            rows: 0,
            cols,
            col_stride: 0,
        };
        let mut rows = TaskRowsRaw {
            a: empty(DOF),
            b: core::ptr::null_mut(),
            w: core::ptr::null_mut(),
            g: MatMutRaw {
                ptr: g.as_mut_ptr(),
                rows: 1,
                cols: DOF,
                col_stride: 1,
            },
            h: h.as_mut_ptr(),
            c: empty(DOF),
            d: core::ptr::null_mut(),
            outputs: out.as_mut_ptr(),
            lower: lo.as_mut_ptr(),
            upper: up.as_mut_ptr(),
        };
        let status = (vt.update)(inst, &tick_raw, &mut rows, &mut err);
        assert_eq!(status, STATUS_OK, "{}", error_text(&buf, &err));
        assert_eq!(g, [1.0, 0.0, 0.0]);
        assert_close(h[0], -0.05 / DT, 1e-9, "h");
        assert_close(out[0], 0.05, 1e-15, "min_distance");
        assert_eq!((desc.destroy)(inst, &mut err), STATUS_OK);

        // Create errors come back as STATUS_ERROR with the message.
        let set = param_set(&[("shape", Val::T("cylinder"))]);
        assert_eq!(
            (desc.create)(set.values.as_ptr(), set.values.len(), &mut inst, &mut err),
            STATUS_ERROR
        );
        assert!(
            error_text(&buf, &err).contains("needs `radius` > 0"),
            "{}",
            error_text(&buf, &err)
        );
    }
}
