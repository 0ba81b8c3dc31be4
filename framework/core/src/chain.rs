//! Generic serial composition of robots: each robot is mounted on the previous one's tool
//! frame; the chain forms the augmented state, every frame's world pose and every frame's
//! 6×N world-frame Jacobian from each robot's own forward kinematics and Jacobian
//! (eqs (10)-(12) of Kapoor et al. generalised to any number of robots). There is no
//! special case for any particular robot.

use nalgebra::{DMatrix, DVector, IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

use crate::model::{ModelError, RobotEval, RobotModel};
use fulcrum_types::Coord;

/// A robot of the chain and where it is mounted.
pub struct Link {
    /// Instance name from the scene (unique), e.g. `lars`.
    pub name: String,
    /// The robot.
    pub model: Box<dyn RobotModel>,
    /// `T_parent_base`: pose of this robot's base in the frame it is mounted on.
    pub mount: IsometryMatrix3<f64>,
    /// The frame it is mounted on: `None` for the previous robot's tool (the world for the
    /// first robot: a serial chain), or a frame of the world or of a robot before it
    /// (`world`, `torso.tool`, `torso.right_mount`): robots mounted on one frame share the
    /// joints above it, and the chain is a tree.
    pub on: Option<String>,
}

struct LinkState {
    offset: usize,
    dof: usize,
    act_offset: usize,
    n_act: usize,
    eval: RobotEval,
    /// Frame index of what it is mounted on (always an earlier frame).
    parent_frame: usize,
    /// Frame indices of its base, of its first published frame, and of its tool.
    base_frame: usize,
    first_published: usize,
    tool_frame: usize,
}

/// One named frame of the chain.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameInfo {
    /// `world`, `NAME.base`, `NAME.FRAME` (a frame the robot publishes), `NAME.tool`, or
    /// `gripper` (the last tool frame).
    pub name: String,
    /// For a published frame: the robot (link index) and its index among the robot's
    /// frames. Published frames are evaluated only once asked for ([`Chain::ask_frame`]).
    pub published: Option<(usize, usize)>,
}

/// A composed chain with its evaluation buffers (allocated once in [`Chain::new`]).
pub struct Chain {
    links: Vec<Link>,
    states: Vec<LinkState>,
    joints: Vec<Coord>,
    actuators: Vec<Coord>,
    frames: Vec<FrameInfo>,
    /// `T_world_frame` per frame.
    poses: Vec<IsometryMatrix3<f64>>,
    /// World-frame Jacobian `[v; ω]` (6 × dof) per frame.
    jacobians: Vec<DMatrix<f64>>,
    actuator_values: DVector<f64>,
    actuator_jacobian: DMatrix<f64>,
    /// Frame indices of the tools: the tool of every robot nothing is mounted on.
    tools: Vec<usize>,
}

/// Errors of composition and evaluation.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainError {
    /// The chain has no robot.
    Empty,
    /// Two robots share an instance name.
    DuplicateName {
        /// The name.
        name: String,
    },
    /// A state vector of the wrong length.
    StateLength {
        /// Expected length (the chain's DoF).
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// A robot failed to evaluate.
    Robot {
        /// Robot instance name.
        robot: String,
        /// What it reported.
        error: ModelError,
    },
    /// A robot is mounted on a frame that no robot before it has.
    UnknownMount {
        /// The robot.
        robot: String,
        /// The frame named.
        frame: String,
        /// The frames it could be mounted on.
        known: Vec<String>,
    },
    /// Two frames of the chain would have one name (a robot publishing `base` or `tool`).
    DuplicateFrame {
        /// The name.
        name: String,
    },
    /// A robot produced NaN or infinite output.
    NonFinite {
        /// Robot instance name.
        robot: String,
        /// Which output (`pose`, `jacobian`, `actuators`, `actuator_jacobian`).
        output: &'static str,
    },
}

impl std::fmt::Display for ChainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChainError::Empty => write!(f, "the chain has no robot: add at least one [[robot]]"),
            ChainError::DuplicateName { name } => {
                write!(
                    f,
                    "two robots are named `{name}`: give each a unique `name`"
                )
            }
            ChainError::StateLength { expected, found } => write!(
                f,
                "state has {found} values but the chain has {expected} joints"
            ),
            ChainError::Robot { robot, error } => write!(f, "robot `{robot}`: {error}"),
            ChainError::UnknownMount {
                robot,
                frame,
                known,
            } => write!(
                f,
                "robot `{robot}` is mounted on `{frame}`, which is not a frame of the world or \
                 of a robot before it; one of: {}",
                known.join(", ")
            ),
            ChainError::DuplicateFrame { name } => write!(
                f,
                "two frames of the chain are named `{name}`: a robot may not publish a frame \
                 named `base` or `tool`, nor one name twice"
            ),
            ChainError::NonFinite { robot, output } => {
                write!(f, "robot `{robot}` produced a non-finite {output}")
            }
        }
    }
}

impl std::error::Error for ChainError {}

fn skew_mul_sub(jac: &mut DMatrix<f64>, r: &Vector3<f64>, cols: usize) {
    // v ← v + ω × r  ==  v − r × ω, for the first `cols` columns (a rigid shift of the
    // reference point by r). Over the 6-row columns as slices (column-major).
    for col in jac.as_mut_slice().chunks_exact_mut(6).take(cols) {
        let w = Vector3::new(col[3], col[4], col[5]);
        let dv = w.cross(r);
        col[0] += dv.x;
        col[1] += dv.y;
        col[2] += dv.z;
    }
}

/// `dst ← src` for two matrices of one shape, as one slice copy (`DMatrix::copy_from`
/// goes element by element).
fn copy_matrix(dst: &mut DMatrix<f64>, src: &DMatrix<f64>) {
    dst.as_mut_slice().copy_from_slice(src.as_slice());
}

/// Reads a column-major 4×4 into an isometry (robots are expected to return proper
/// rotations; the matrix is taken as is, without re-orthonormalisation).
pub fn isometry_from_column_major(m: &[f64; 16]) -> IsometryMatrix3<f64> {
    let rot = Matrix3::new(m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]);
    IsometryMatrix3::from_parts(
        Translation3::new(m[12], m[13], m[14]),
        Rotation3::from_matrix_unchecked(rot),
    )
}

impl Chain {
    /// Composes `links` in series (each on the previous one's tool frame).
    pub fn new(links: Vec<Link>) -> Result<Self, ChainError> {
        check_link_names(&links)?;
        let layout = Layout::of(&links)?;
        check_frame_names(&layout.frames)?;
        let Layout {
            states,
            frames,
            raw_joints,
            raw_acts,
            dof: offset,
            n_act: act_offset,
        } = layout;
        let joints = qualify(raw_joints);
        let actuators = qualify(raw_acts);
        let poses = unasked_poses(&frames);
        let jacobians = unasked_jacobians(&frames, offset);
        let tools = tool_frames(&states);
        let mut chain = Chain {
            tools,
            links,
            states,
            poses,
            jacobians,
            actuator_values: DVector::zeros(act_offset),
            actuator_jacobian: DMatrix::zeros(act_offset, offset),
            joints,
            actuators,
            frames,
        };
        // A robot mounted on a published frame needs that frame every tick.
        for li in 0..chain.states.len() {
            let parent = chain.states[li].parent_frame;
            chain.ask_frame(parent);
        }
        Ok(chain)
    }

    /// Asks for frame `i` at every later evaluation (at setup: it allocates). The base,
    /// tool, world and gripper frames are always evaluated; a published frame only once
    /// asked for. False when there is no frame `i`.
    pub fn ask_frame(&mut self, i: usize) -> bool {
        match self.frames.get(i).map(|f| f.published) {
            None => false,
            Some(None) => true,
            Some(Some((li, k))) => {
                self.states[li].eval.ask_frame(k);
                true
            }
        }
    }

    /// Asks for every frame (`fulcrum kinematics`, the Jacobian check).
    pub fn ask_all_frames(&mut self) {
        for i in 0..self.frames.len() {
            self.ask_frame(i);
        }
    }

    /// True when frame `i` is evaluated (not a published frame nobody asked for).
    pub fn frame_is_live(&self, i: usize) -> bool {
        match self.frames.get(i).map(|f| f.published) {
            None => false,
            Some(None) => true,
            Some(Some((li, k))) => self.states[li].eval.asked_position(k).is_some(),
        }
    }

    /// Number of state coordinates (columns of every Jacobian).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
    /// The augmented state's coordinates, in order. Names are the robots' own joint names
    /// when unique in the chain, else `ROBOT.JOINT`.
    pub fn joints(&self) -> &[Coord] {
        &self.joints
    }
    /// Mutable access to the joints (the scene overrides limits).
    pub fn joints_mut(&mut self) -> &mut [Coord] {
        &mut self.joints
    }
    /// The chain's actuator coordinates, in order (names qualified as for joints).
    pub fn actuators(&self) -> &[Coord] {
        &self.actuators
    }
    /// Mutable access to the actuators (the scene overrides limits).
    pub fn actuators_mut(&mut self) -> &mut [Coord] {
        &mut self.actuators
    }
    /// The robots.
    pub fn links(&self) -> &[Link] {
        &self.links
    }
    /// Range of state indices that belong to link `i`.
    pub fn link_joint_range(&self, i: usize) -> std::ops::Range<usize> {
        let s = &self.states[i];
        s.offset..s.offset + s.dof
    }
    /// Range of actuator indices that belong to link `i`.
    pub fn link_actuator_range(&self, i: usize) -> std::ops::Range<usize> {
        let s = &self.states[i];
        s.act_offset..s.act_offset + s.n_act
    }
    /// The frames: `world`, then per robot `NAME.base`, the frames it publishes
    /// (`NAME.FRAME`), `NAME.tool`, then `gripper`.
    pub fn frames(&self) -> &[FrameInfo] {
        &self.frames
    }
    /// Index of a frame by name.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }
    /// The tools, in scene order: the tool frame (`NAME.tool`) of every robot that no
    /// other robot is mounted on. A serial chain has one, the gripper's; a tree has one
    /// per branch.
    pub fn tools(&self) -> &[usize] {
        &self.tools
    }
    /// Index of the gripper frame (the last).
    pub fn gripper_index(&self) -> usize {
        self.frames.len() - 1
    }

    /// Evaluates every robot at `q` and composes poses and Jacobians. Allocates nothing.
    pub fn evaluate(&mut self, q: &[f64]) -> Result<(), ChainError> {
        let n = self.dof();
        if q.len() != n {
            return Err(ChainError::StateLength {
                expected: n,
                found: q.len(),
            });
        }
        self.poses[0] = IsometryMatrix3::identity();
        self.jacobians[0].fill(0.0);
        for (li, link) in self.links.iter_mut().enumerate() {
            let st = &mut self.states[li];
            // Base frame: rigidly attached to the frame it is mounted on, which comes
            // before it (the world, the previous tool, or any earlier robot's frame).
            let (prev, pose) = (st.parent_frame, self.poses[st.parent_frame]);
            let base = pose * link.mount;
            let bi = st.base_frame;
            let r = base.translation.vector - pose.translation.vector;
            let (before, after) = self.jacobians.split_at_mut(bi);
            copy_matrix(&mut after[0], &before[prev]);
            skew_mul_sub(&mut after[0], &r, st.offset);
            self.poses[bi] = base;

            // Tool frame (and asked published frames): the robot's own motion.
            link.model
                .evaluate(&q[st.offset..st.offset + st.dof], &mut st.eval)
                .map_err(|error| ChainError::Robot {
                    robot: link.name.clone(),
                    error,
                })?;
            check_finite(&link.name, &st.eval)?;
            let tool = base * isometry_from_column_major(&st.eval.pose);
            let own = st.eval.jacobian.as_slice();
            compose(
                &mut self.jacobians,
                bi,
                st.tool_frame,
                &base,
                &tool,
                own,
                st,
            );
            self.poses[st.tool_frame] = tool;
            for (a, &k) in st.eval.frame_indices.iter().enumerate() {
                let fi = st.first_published + k;
                let mut m = [0.0; 16];
                m.copy_from_slice(&st.eval.frame_poses[16 * a..16 * a + 16]);
                let frame = base * isometry_from_column_major(&m);
                let n = 6 * st.dof;
                let own = &st.eval.frame_jacobians[n * a..n * (a + 1)];
                compose(&mut self.jacobians, bi, fi, &base, &frame, own, st);
                self.poses[fi] = frame;
            }

            // Actuators of this robot depend only on its own joints.
            if st.n_act > 0 {
                self.actuator_values.as_mut_slice()[st.act_offset..st.act_offset + st.n_act]
                    .copy_from_slice(&st.eval.actuators[..st.n_act]);
                let lda = self.actuator_jacobian.nrows();
                let dst = self.actuator_jacobian.as_mut_slice();
                let own = st.eval.actuator_jacobian.as_slice().chunks_exact(st.n_act);
                for (c, src) in own.take(st.dof).enumerate() {
                    let at = (st.offset + c) * lda + st.act_offset;
                    dst[at..at + st.n_act].copy_from_slice(src);
                }
            }
        }
        // The gripper is the last robot's tool.
        let g = self.frames.len() - 1;
        let last = self.states.last().map_or(0, |st| st.tool_frame);
        self.poses[g] = self.poses[last];
        let (before, after) = self.jacobians.split_at_mut(g);
        copy_matrix(&mut after[0], &before[last]);
        Ok(())
    }

    /// `T_world_frame` of frame `i` after [`Chain::evaluate`].
    pub fn pose(&self, i: usize) -> &IsometryMatrix3<f64> {
        &self.poses[i]
    }
    /// World-frame Jacobian (6 × dof, `[v; ω]`, v of the frame origin) of frame `i`.
    pub fn jacobian(&self, i: usize) -> &DMatrix<f64> {
        &self.jacobians[i]
    }
    /// `T_world_gripper`.
    pub fn gripper_pose(&self) -> &IsometryMatrix3<f64> {
        &self.poses[self.frames.len() - 1]
    }
    /// The gripper's world-frame Jacobian J_xs (eq 12).
    pub fn gripper_jacobian(&self) -> &DMatrix<f64> {
        &self.jacobians[self.frames.len() - 1]
    }
    /// Actuator values after [`Chain::evaluate`].
    pub fn actuator_values(&self) -> &DVector<f64> {
        &self.actuator_values
    }
    /// Actuator Jacobian (n_actuators × dof), block-diagonal by robot.
    pub fn actuator_jacobian(&self) -> &DMatrix<f64> {
        &self.actuator_jacobian
    }
    /// `T_base_tool` of link `i` from the last evaluation.
    pub fn link_pose(&self, i: usize) -> IsometryMatrix3<f64> {
        isometry_from_column_major(&self.states[i].eval.pose)
    }
}

/// World Jacobian of frame `fi` of a robot whose base is frame `bi` (`bi < fi`): the base's
/// columns shifted to the frame's origin, then the robot's own block `own` (6 × dof in its
/// base frame) rotated into the world.
fn compose(
    jacobians: &mut [DMatrix<f64>],
    bi: usize,
    fi: usize,
    base: &IsometryMatrix3<f64>,
    frame: &IsometryMatrix3<f64>,
    own: &[f64],
    st: &LinkState,
) {
    let r = frame.translation.vector - base.translation.vector;
    let (before, after) = jacobians.split_at_mut(fi);
    let jt = &mut after[0];
    copy_matrix(jt, &before[bi]);
    skew_mul_sub(jt, &r, st.offset);
    let rb = base.rotation.matrix();
    let cols = jt.as_mut_slice()[6 * st.offset..].chunks_exact_mut(6);
    for (src, dst) in own.chunks_exact(6).take(st.dof).zip(cols) {
        let v = rb * Vector3::new(src[0], src[1], src[2]);
        let w = rb * Vector3::new(src[3], src[4], src[5]);
        dst[..3].copy_from_slice(v.as_slice());
        dst[3..].copy_from_slice(w.as_slice());
    }
}

fn check_finite(robot: &str, e: &RobotEval) -> Result<(), ChainError> {
    let bad = |output| {
        Err(ChainError::NonFinite {
            robot: robot.to_string(),
            output,
        })
    };
    // Over plain slices (nalgebra's matrix iterator is slower); same verdicts.
    let finite = |s: &[f64]| s.iter().all(|v| v.is_finite());
    if !finite(&e.pose) {
        return bad("pose");
    }
    if !finite(e.jacobian.as_slice()) {
        return bad("jacobian");
    }
    if !finite(&e.actuators) {
        return bad("actuators");
    }
    if !finite(e.actuator_jacobian.as_slice()) {
        return bad("actuator_jacobian");
    }
    if !finite(&e.frame_poses) {
        return bad("frame pose");
    }
    if !finite(&e.frame_jacobians) {
        return bad("frame jacobian");
    }
    Ok(())
}

/// The chain's frames, its robots' places in the state and their coordinates (unqualified),
/// as [`Chain::new`] lays them out from the links.
struct Layout {
    states: Vec<LinkState>,
    frames: Vec<FrameInfo>,
    raw_joints: Vec<(String, Coord)>,
    raw_acts: Vec<(String, Coord)>,
    /// Total joints and actuators.
    dof: usize,
    n_act: usize,
}

impl Layout {
    fn of(links: &[Link]) -> Result<Self, ChainError> {
        let mut states = Vec::new();
        let mut raw_joints: Vec<(String, Coord)> = Vec::new();
        let mut raw_acts: Vec<(String, Coord)> = Vec::new();
        let (mut offset, mut act_offset) = (0, 0);
        let mut frames = vec![FrameInfo {
            name: "world".into(),
            published: None,
        }];
        let mut previous_tool = 0;
        for (li, l) in links.iter().enumerate() {
            let dof = l.model.joints().len();
            let n_act = l.model.actuators().len();
            let parent_frame = mount_frame(l, &frames, previous_tool)?;
            let base_frame = frames.len();
            frames.push(FrameInfo {
                name: format!("{}.base", l.name),
                published: None,
            });
            let first_published = frames.len();
            for (k, f) in l.model.frames().iter().enumerate() {
                frames.push(FrameInfo {
                    name: format!("{}.{f}", l.name),
                    published: Some((li, k)),
                });
            }
            let tool_frame = frames.len();
            frames.push(FrameInfo {
                name: format!("{}.tool", l.name),
                published: None,
            });
            previous_tool = tool_frame;
            states.push(LinkState {
                offset,
                dof,
                act_offset,
                n_act,
                eval: RobotEval::new(dof, n_act),
                parent_frame,
                base_frame,
                first_published,
                tool_frame,
            });
            raw_joints.extend(l.model.joints().iter().map(|j| (l.name.clone(), j.clone())));
            raw_acts.extend(
                l.model
                    .actuators()
                    .iter()
                    .map(|a| (l.name.clone(), a.clone())),
            );
            offset += dof;
            act_offset += n_act;
        }
        frames.push(FrameInfo {
            name: "gripper".into(),
            published: None,
        });
        Ok(Layout {
            states,
            frames,
            raw_joints,
            raw_acts,
            dof: offset,
            n_act: act_offset,
        })
    }
}

fn check_link_names(links: &[Link]) -> Result<(), ChainError> {
    if links.is_empty() {
        return Err(ChainError::Empty);
    }
    for (i, l) in links.iter().enumerate() {
        if links[..i].iter().any(|o| o.name == l.name) {
            return Err(ChainError::DuplicateName {
                name: l.name.clone(),
            });
        }
    }
    Ok(())
}

/// The index of the frame a link is mounted on, among the frames laid out before it.
fn mount_frame(l: &Link, frames: &[FrameInfo], previous_tool: usize) -> Result<usize, ChainError> {
    Ok(match &l.on {
        None => previous_tool,
        Some(name) => {
            frames
                .iter()
                .position(|f| &f.name == name)
                .ok_or_else(|| ChainError::UnknownMount {
                    robot: l.name.clone(),
                    frame: name.clone(),
                    known: frames.iter().map(|f| f.name.clone()).collect(),
                })?
        }
    })
}

fn check_frame_names(frames: &[FrameInfo]) -> Result<(), ChainError> {
    for (i, f) in frames.iter().enumerate() {
        if frames[..i].iter().any(|o| o.name == f.name) {
            return Err(ChainError::DuplicateFrame {
                name: f.name.clone(),
            });
        }
    }
    Ok(())
}

// A published frame nobody asked for reads NaN: a task that reads it by mistake
// fails loudly instead of steering on a stale or zero pose.
fn unasked_poses(frames: &[FrameInfo]) -> Vec<IsometryMatrix3<f64>> {
    frames
        .iter()
        .map(|f| match f.published {
            None => IsometryMatrix3::identity(),
            Some(_) => IsometryMatrix3::from_parts(
                Translation3::new(f64::NAN, f64::NAN, f64::NAN),
                Rotation3::from_matrix_unchecked(Matrix3::from_element(f64::NAN)),
            ),
        })
        .collect()
}

/// Zero for the frames always evaluated; NaN, like [`unasked_poses`], for a published one.
fn unasked_jacobians(frames: &[FrameInfo], dof: usize) -> Vec<DMatrix<f64>> {
    frames
        .iter()
        .map(|f| match f.published {
            None => DMatrix::zeros(6, dof),
            Some(_) => DMatrix::from_element(6, dof, f64::NAN),
        })
        .collect()
}

/// The tool frames of the robots nothing is mounted on.
fn tool_frames(states: &[LinkState]) -> Vec<usize> {
    states
        .iter()
        .filter(|st| !states.iter().any(|o| o.parent_frame == st.tool_frame))
        .map(|st| st.tool_frame)
        .collect()
}

/// Keeps a robot's own coordinate names where they are unique in the chain; qualifies the
/// others as `ROBOT.NAME` (e.g. two SLU segments: `slu1.theta_l`, `slu2.theta_l`).
fn qualify(raw: Vec<(String, Coord)>) -> Vec<Coord> {
    let count = |n: &str| raw.iter().filter(|(_, c)| c.name == n).count();
    raw.iter()
        .map(|(robot, c)| {
            let mut c = c.clone();
            if count(&c.name) > 1 {
                c.name = format!("{robot}.{}", c.name);
            }
            c
        })
        .collect()
}
