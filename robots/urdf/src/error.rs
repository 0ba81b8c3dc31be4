//! Why a URDF chain could not be made. Each variant carries what the message needs, and
//! the message says what is wrong and what would be right.

use std::fmt;

use crate::model::TipOffset;

/// The largest URDF accepted, in bytes. A bound so that a wrong path (a disk image, a log)
/// fails at once instead of filling memory; real URDFs are well below it (a 20 000-link
/// chain is about 10 MB).
pub const MAX_URDF_BYTES: u64 = 64 * 1024 * 1024;

/// How many link names an [`UrdfError::UnknownLink`] lists.
pub(crate) const KNOWN_LINKS_SHOWN: usize = 10;

#[derive(Debug, Clone, PartialEq)]
pub enum UrdfError {
    /// The file could not be read.
    Io {
        path: String,
        kind: std::io::ErrorKind,
        message: String,
    },
    /// The file (or text) is larger than [`MAX_URDF_BYTES`].
    TooLarge { path: String, size: u64, max: u64 },
    /// Not well-formed XML, or not a URDF that urdf-rs accepts.
    Parse { file: String, message: String },
    /// `base` or `tip` names no `<link>`. `known` has the first few link names of the file,
    /// `total` how many it has.
    UnknownLink {
        file: String,
        name: String,
        known: Vec<String>,
        total: usize,
    },
    /// Two `<link>` elements with one name.
    DuplicateLink { name: String },
    /// Two `<joint>` elements with one name.
    DuplicateJoint { name: String },
    /// `base` is not on the way from `tip` up to the root of the tree (`root`).
    NotAncestor {
        base: String,
        tip: String,
        root: String,
    },
    /// A link is the child of two joints: the links do not form a tree.
    TwoParents {
        link: String,
        first: String,
        second: String,
    },
    /// Walking up from `tip` came back to `link`: the joints listed form a loop.
    Cycle { link: String, joints: Vec<String> },
    /// A joint of a type the chain cannot have (floating, planar, spherical) on the chain.
    UnsupportedJoint { joint: String, kind: String },
    /// A revolute or prismatic state joint without `<limit>` (which the URDF spec requires).
    MissingLimit { joint: String, kind: String },
    /// `lower > upper`, or an infinity on the wrong side.
    BadLimits {
        joint: String,
        lower: f64,
        upper: f64,
    },
    /// A NaN or infinity where a finite number is needed (`field` says which).
    NonFinite {
        joint: String,
        field: String,
        values: Vec<f64>,
    },
    /// A moving joint whose `<axis>` is zero (or too short to normalize).
    ZeroAxis { joint: String, axis: [f64; 3] },
    /// A chain joint mimics a joint that does not exist.
    MimicUnknownSource { joint: String, source: String },
    /// A chain joint mimics a joint that is not one of the chain's state joints.
    MimicSourceOffChain { joint: String, source: String },
    /// A chain joint mimics a joint that does not move (fixed, floating, ...).
    MimicSourceNotMoving {
        joint: String,
        source: String,
        kind: String,
    },
    /// Mimic relations that loop (each joint mimics the next, the last the first).
    MimicCycle { joints: Vec<String> },
    /// The tool offset given with the chain has a NaN or an infinity.
    NonFiniteTipOffset { offset: TipOffset },
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use UrdfError::*;
        match self {
            Io { .. } | TooLarge { .. } | Parse { .. } | UnknownLink { .. } => self.fmt_file(f),
            DuplicateLink { .. }
            | DuplicateJoint { .. }
            | NotAncestor { .. }
            | TwoParents { .. }
            | Cycle { .. } => self.fmt_tree(f),
            UnsupportedJoint { .. }
            | MissingLimit { .. }
            | BadLimits { .. }
            | NonFinite { .. }
            | ZeroAxis { .. }
            | NonFiniteTipOffset { .. } => self.fmt_joint(f),
            MimicUnknownSource { .. }
            | MimicSourceOffChain { .. }
            | MimicSourceNotMoving { .. }
            | MimicCycle { .. } => self.fmt_mimic(f),
        }
    }
}

impl UrdfError {
    /// The file itself: unreadable, too large, not a URDF, no such link.
    fn fmt_file(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use UrdfError::*;
        match self {
            Io {
                path,
                kind,
                message,
            } => write!(
                f,
                "cannot read the URDF file {path}: {message} ({kind:?}); give the path of a \
                 readable URDF file"
            ),
            TooLarge { path, size, max } => write!(
                f,
                "the URDF {path} is {size} bytes, more than the {max} bytes ({} MiB) accepted; \
                 is it the right file?",
                max / (1024 * 1024)
            ),
            Parse { file, message } => write!(
                f,
                "{file} is not a URDF that can be read (well-formed XML with a <robot> of \
                 <link> and <joint> elements is expected): {message}"
            ),
            UnknownLink {
                file,
                name,
                known,
                total,
            } => {
                write!(f, "{file} has no link named `{name}`")?;
                if known.is_empty() {
                    return write!(f, "; it has no <link> at all");
                }
                write!(f, "; its {total} links include: {}", known.join(", "))?;
                if *total > known.len() {
                    write!(f, ", ...")?;
                }
                Ok(())
            }
            // The other variants are written by their own group.
            _ => Ok(()),
        }
    }

    /// The links and joints do not form a tree, or the chain is not on one path.
    fn fmt_tree(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use UrdfError::*;
        match self {
            DuplicateLink { name } => write!(
                f,
                "two <link> elements are named `{name}`; link names must be unique"
            ),
            DuplicateJoint { name } => write!(
                f,
                "two <joint> elements are named `{name}`; joint names must be unique"
            ),
            NotAncestor { base, tip, root } => write!(
                f,
                "link `{base}` is not an ancestor of link `{tip}` (going up from `{tip}` \
                 reaches the root `{root}` without meeting `{base}`); the base must be a link \
                 between the root and the tip, e.g. `{root}`"
            ),
            TwoParents {
                link,
                first,
                second,
            } => write!(
                f,
                "link `{link}` is the child of two joints, `{first}` and `{second}`; in a URDF \
                 every link has at most one parent joint (the links form a tree)"
            ),
            Cycle { link, joints } => write!(
                f,
                "the joints {} form a loop through link `{link}` (it is its own ancestor); a \
                 URDF's links must form a tree",
                quoted(joints)
            ),
            // The other variants are written by their own group.
            _ => Ok(()),
        }
    }

    /// A joint of the chain (or the tool offset) has a value the chain cannot take.
    fn fmt_joint(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use UrdfError::*;
        match self {
            UnsupportedJoint { joint, kind } => write!(
                f,
                "joint `{joint}` on the chain is `{kind}`; a chain supports revolute, \
                 continuous, prismatic and fixed joints (choose a base and tip that avoid it)"
            ),
            MissingLimit { joint, kind } => write!(
                f,
                "joint `{joint}` ({kind}) has no <limit> (or an all-zero one, which reads the \
                 same); the URDF spec requires <limit lower=\"..\" upper=\"..\" \
                 velocity=\"..\" effort=\"..\"/> on revolute and prismatic joints"
            ),
            BadLimits {
                joint,
                lower,
                upper,
            } => write!(
                f,
                "joint `{joint}` has limits lower = {lower}, upper = {upper}; lower must be at \
                 most upper"
            ),
            NonFinite {
                joint,
                field,
                values,
            } => write!(
                f,
                "joint `{joint}` has a non-finite {field} {values:?}; it must be finite numbers"
            ),
            ZeroAxis { joint, axis } => write!(
                f,
                "joint `{joint}` has axis {axis:?}, of (near) zero length; a moving joint needs \
                 a nonzero <axis xyz=\"..\"/> (its direction is used, normalized)"
            ),
            NonFiniteTipOffset { offset } => write!(
                f,
                "the tip offset (translation {:?}, rpy {:?}) is not finite; give finite numbers",
                offset.translation, offset.rpy
            ),

            // The other variants are written by their own group.
            _ => Ok(()),
        }
    }

    /// A `<mimic>` relation that cannot be followed.
    fn fmt_mimic(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use UrdfError::*;
        match self {
            MimicUnknownSource { joint, source } => write!(
                f,
                "joint `{joint}` mimics `{source}`, which is no joint of the file; name an \
                 existing joint in <mimic joint=\"..\"/>"
            ),
            MimicSourceOffChain { joint, source } => write!(
                f,
                "joint `{joint}` mimics `{source}`, which is not a moving joint of the chain; \
                 the joint it follows must be between the chain's base and tip"
            ),
            MimicSourceNotMoving {
                joint,
                source,
                kind,
            } => write!(
                f,
                "joint `{joint}` mimics `{source}`, a `{kind}` joint; it must follow a \
                 revolute, continuous or prismatic joint"
            ),
            MimicCycle { joints } => write!(
                f,
                "the mimic relations of joints {} loop; a mimic chain must end at a joint \
                 without <mimic>",
                quoted(joints)
            ),
            // The other variants are written by their own group.
            _ => Ok(()),
        }
    }
}

impl std::error::Error for UrdfError {}

fn quoted(names: &[String]) -> String {
    let q: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
    q.join(", ")
}
