//! The public model: a serial chain read from a URDF, its state joints and link frames,
//! and [`UrdfChain::evaluate`], the pose and Jacobian of the tool (and of chosen links).
//!
//! Loading validates the chain and precomputes it (see `chain.rs`); evaluating is one
//! allocation-free forward pass (see `kinematics.rs`).

use std::io::Read;
use std::path::Path;

pub use crate::error::{UrdfError, MAX_URDF_BYTES};
use crate::kinematics::Kinematics;

/// How a state joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A rotation about the axis, between limits.
    Revolute,
    /// A rotation about the axis without limits.
    Continuous,
    /// A slide along the axis, between limits.
    Prismatic,
}

/// One state joint of the chain (radians or metres; speeds per second).
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    /// The URDF joint name.
    pub name: String,
    pub kind: JointKind,
    /// From `<limit lower>`; `-inf` for a continuous joint (and for a URDF 1.2 limit that
    /// leaves it out).
    pub lower: f64,
    /// From `<limit upper>`; `+inf` for a continuous joint (and for a URDF 1.2 limit that
    /// leaves it out).
    pub upper: f64,
    /// From `<limit velocity>`; `f64::INFINITY` when that is missing, zero or negative
    /// (with a line in [`UrdfChain::warnings`]).
    pub max_speed: f64,
}

/// A constant transform after the tip link: the tool frame in the tip link's frame,
/// Trans(translation) · Rz(yaw) · Ry(pitch) · Rx(roll), as a URDF `<origin>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipOffset {
    pub translation: [f64; 3],
    /// Roll, pitch, yaw (radians), fixed axes, as URDF `rpy`.
    pub rpy: [f64; 3],
}

/// Where [`UrdfChain::evaluate`] writes the pose and Jacobian of link `frames()[index]`.
#[derive(Debug)]
pub struct FrameOut<'a> {
    /// An index into [`UrdfChain::frames`].
    pub index: usize,
    /// T_base_link, column-major 4×4.
    pub pose: &'a mut [f64; 16],
    /// 6 × n, column-major, as the tool's.
    pub jacobian: &'a mut [f64],
}

/// The kinematic chain from a base link to a tip link of a URDF.
///
/// Joint semantics: revolute, continuous and prismatic joints are state joints (unless
/// they mimic another); fixed joints are folded into constant transforms; floating,
/// planar (and urdf-rs's spherical) joints on the chain are refused. A mimic joint moves
/// by `multiplier·q_source + offset` and adds `multiplier ×` its own column to its source's
/// column. A mimic of a mimic is resolved transitively (the multipliers multiply, the
/// offsets compose), through joints on or off the chain, to a joint without `<mimic>`,
/// which must be a state joint of the chain; a loop of mimics is refused.
#[derive(Debug, Clone)]
pub struct UrdfChain {
    pub(crate) joints: Vec<JointInfo>,
    pub(crate) frames: Vec<String>,
    pub(crate) warnings: Vec<String>,
    pub(crate) kin: Kinematics,
}

impl UrdfChain {
    /// Reads `path` (a URDF file) and extracts the chain from link `base` to link `tip`.
    ///
    /// A file larger than [`MAX_URDF_BYTES`] is refused before it is read.
    pub fn load(
        path: &Path,
        base: &str,
        tip: &str,
        tip_offset: Option<TipOffset>,
    ) -> Result<Self, UrdfError> {
        let label = path.display().to_string();
        let text = read_bounded(path, &label)?;
        Self::from_str(&text, &label, base, tip, tip_offset)
    }

    /// As [`UrdfChain::load`], from the URDF text; `file_label` names it in errors.
    pub fn from_str(
        text: &str,
        file_label: &str,
        base: &str,
        tip: &str,
        tip_offset: Option<TipOffset>,
    ) -> Result<Self, UrdfError> {
        if text.len() as u64 > MAX_URDF_BYTES {
            return Err(UrdfError::TooLarge {
                path: file_label.to_string(),
                size: text.len() as u64,
                max: MAX_URDF_BYTES,
            });
        }
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse {
            file: file_label.to_string(),
            message: e.to_string(),
        })?;
        // urdf-rs reads any root element as the robot: say so when it is not <robot>.
        if let Some(root) = root_element(text).filter(|r| *r != "robot" && !r.ends_with(":robot")) {
            return Err(UrdfError::Parse {
                file: file_label.to_string(),
                message: format!("its root element is <{root}>, not <robot>"),
            });
        }
        crate::chain::build(&robot, file_label, base, tip, tip_offset)
    }

    /// The chain's state joints, base to tip (mimic joints are not among them).
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    /// Every link of the chain from base to tip, both included (URDF link names).
    pub fn frames(&self) -> &[String] {
        &self.frames
    }

    /// What loading accepted but found doubtful (e.g. a missing velocity limit).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Writes T_base_tip · T_tip_offset (the tool) as a column-major 4×4 into `tool_pose`
    /// and its Jacobian into `tool_jacobian`: 6 × n column-major (n = `joints().len()`),
    /// column j = the twist [v; ω] of the tool frame relative to the base, in base axes,
    /// v = the velocity of the tool frame's origin, per unit rate of joint j. For each
    /// [`FrameOut`] the same for link `frames()[index]` (columns of joints beyond that link
    /// are 0, except that of a joint which a mimic joint before the link follows). Frames
    /// not asked for cost nothing. Every element of every buffer is written.
    ///
    /// Wrong sizes do not panic: if `q.len()` or `tool_jacobian.len()` is wrong, every
    /// buffer is filled with NaN; a `FrameOut` with an index out of range or a Jacobian of
    /// the wrong length gets NaN in its two buffers, and the others are computed.
    pub fn evaluate(
        &self,
        q: &[f64],
        tool_pose: &mut [f64; 16],
        tool_jacobian: &mut [f64],
        frames: &mut [FrameOut<'_>],
    ) {
        self.kin.evaluate(q, tool_pose, tool_jacobian, frames);
    }

    /// As [`UrdfChain::evaluate`], the frames in the plugin ABI's flat layout: link
    /// `indices[i]` writes its pose to `poses[16 i..16 i + 16]` and its Jacobian to
    /// `jacobians[6 n i..6 n (i + 1)]`. Allocates nothing.
    pub fn evaluate_flat(
        &self,
        q: &[f64],
        tool_pose: &mut [f64; 16],
        tool_jacobian: &mut [f64],
        indices: &[usize],
        poses: &mut [f64],
        jacobians: &mut [f64],
    ) {
        let mut flat = crate::kinematics::Flat {
            indices,
            poses,
            jacobians,
            n: self.joints.len(),
        };
        self.kin.evaluate(q, tool_pose, tool_jacobian, &mut flat);
    }
}

/// The name of the first element of well-formed XML `text`, after the prolog (BOM,
/// declaration, processing instructions, comments, DOCTYPE); `None` if it cannot tell.
fn root_element(text: &str) -> Option<&str> {
    let mut rest = text.trim_start_matches('\u{feff}');
    loop {
        rest = rest.trim_start();
        if let Some(r) = rest.strip_prefix("<?") {
            rest = &r[r.find("?>")? + 2..];
        } else if let Some(r) = rest.strip_prefix("<!--") {
            rest = &r[r.find("-->")? + 3..];
        } else if rest.starts_with("<!") {
            // DOCTYPE: up to its '>', past an internal subset in [...] if any.
            let close = match (rest.find('['), rest.find('>')) {
                (Some(b), Some(g)) if b < g => b + rest[b..].find(']')?,
                _ => 0,
            };
            rest = &rest[close + rest[close..].find('>')? + 1..];
        } else {
            let r = rest.strip_prefix('<')?;
            let end = r
                .find(|c: char| c.is_whitespace() || c == '>' || c == '/')
                .unwrap_or(r.len());
            return Some(&r[..end]);
        }
    }
}

/// Reads a file of at most [`MAX_URDF_BYTES`], checking the size before reading (and
/// reading no more than the bound + 1 bytes, in case the file grows meanwhile).
fn read_bounded(path: &Path, label: &str) -> Result<String, UrdfError> {
    let io_err = |e: std::io::Error| UrdfError::Io {
        path: label.to_string(),
        kind: e.kind(),
        message: e.to_string(),
    };
    let too_large = |size| UrdfError::TooLarge {
        path: label.to_string(),
        size,
        max: MAX_URDF_BYTES,
    };
    let file = std::fs::File::open(path).map_err(io_err)?;
    let size = file.metadata().map_err(io_err)?.len();
    if size > MAX_URDF_BYTES {
        return Err(too_large(size));
    }
    let mut bytes = Vec::with_capacity(size as usize);
    file.take(MAX_URDF_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(io_err)?;
    if bytes.len() as u64 > MAX_URDF_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| UrdfError::Parse {
        file: label.to_string(),
        message: format!("not UTF-8 text ({e})"),
    })
}
