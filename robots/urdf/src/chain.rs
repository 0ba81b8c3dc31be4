//! From a parsed URDF to a [`UrdfChain`]: find the path from base to tip, check every
//! joint on it, and precompute the [`Kinematics`].

use std::collections::{HashMap, HashSet};

use urdf_rs::{Joint, JointType, Robot};

use crate::error::KNOWN_LINKS_SHOWN;
use crate::kinematics::{Element, FrameSpec, Kinematics, Motion};
use crate::math::{norm, scale, Transform};
use crate::model::{JointInfo, JointKind, TipOffset, UrdfChain, UrdfError};

/// Axes shorter than this are refused rather than normalized (a typo, not a direction).
const MIN_AXIS_NORM: f64 = 1e-9;

/// Name lookups over the whole file.
struct Index<'r> {
    links: HashSet<&'r str>,
    joints: HashMap<&'r str, &'r Joint>,
    /// Child link → the joint whose child it is.
    parent: HashMap<&'r str, &'r Joint>,
}

pub(crate) fn build(
    robot: &Robot,
    file: &str,
    base: &str,
    tip: &str,
    tip_offset: Option<TipOffset>,
) -> Result<UrdfChain, UrdfError> {
    let index = index(robot)?;
    for name in [base, tip] {
        if !index.links.contains(name) {
            return Err(unknown_link(robot, file, name));
        }
    }
    let path = path_from_base(&index, base, tip)?;
    for j in &path {
        check_joint(j)?;
    }
    let mut warnings = Vec::new();
    let joints = state_joints(&path, &mut warnings)?;
    let tail = match tip_offset {
        None => Transform::IDENTITY,
        Some(o) if o.translation.iter().chain(&o.rpy).all(|v| v.is_finite()) => {
            Transform::from_xyz_rpy(o.translation, o.rpy)
        }
        Some(offset) => return Err(UrdfError::NonFiniteTipOffset { offset }),
    };
    let kin = kinematics(&index, &path, &joints, tail)?;
    let mut frames = Vec::with_capacity(path.len() + 1);
    frames.push(base.to_string());
    frames.extend(path.iter().map(|j| j.child.link.clone()));
    Ok(UrdfChain {
        joints,
        frames,
        warnings,
        kin,
    })
}

/// Builds the name maps, refusing duplicate names and links with two parents.
fn index(robot: &Robot) -> Result<Index<'_>, UrdfError> {
    let mut links = HashSet::with_capacity(robot.links.len());
    for l in &robot.links {
        if !links.insert(l.name.as_str()) {
            return Err(UrdfError::DuplicateLink {
                name: l.name.clone(),
            });
        }
    }
    let mut joints = HashMap::with_capacity(robot.joints.len());
    let mut parent: HashMap<&str, &Joint> = HashMap::with_capacity(robot.joints.len());
    for j in &robot.joints {
        if joints.insert(j.name.as_str(), j).is_some() {
            return Err(UrdfError::DuplicateJoint {
                name: j.name.clone(),
            });
        }
        if let Some(first) = parent.insert(j.child.link.as_str(), j) {
            return Err(UrdfError::TwoParents {
                link: j.child.link.clone(),
                first: first.name.clone(),
                second: j.name.clone(),
            });
        }
    }
    Ok(Index {
        links,
        joints,
        parent,
    })
}

fn unknown_link(robot: &Robot, file: &str, name: &str) -> UrdfError {
    UrdfError::UnknownLink {
        file: file.to_string(),
        name: name.to_string(),
        known: robot
            .links
            .iter()
            .take(KNOWN_LINKS_SHOWN)
            .map(|l| l.name.clone())
            .collect(),
        total: robot.links.len(),
    }
}

/// The joints from `base` down to `tip`. Walks up from `tip` to the root (past `base`, so
/// that a loop above the base is found too); with one parent per link, the walk either
/// ends at a link without a parent joint or comes back to a link it has seen.
fn path_from_base<'r>(
    index: &Index<'r>,
    base: &str,
    tip: &str,
) -> Result<Vec<&'r Joint>, UrdfError> {
    let mut up: Vec<&Joint> = Vec::new();
    let mut seen: HashMap<&str, usize> = HashMap::new();
    let mut base_at = (base == tip).then_some(0);
    let mut link = tip;
    while let Some(&j) = index.parent.get(link) {
        if let Some(from) = seen.insert(link, up.len()) {
            return Err(UrdfError::Cycle {
                link: link.to_string(),
                joints: up[from..].iter().rev().map(|j| j.name.clone()).collect(),
            });
        }
        up.push(j);
        link = j.parent.link.as_str();
        if base_at.is_none() && link == base {
            base_at = Some(up.len());
        }
    }
    let Some(n) = base_at else {
        return Err(UrdfError::NotAncestor {
            base: base.to_string(),
            tip: tip.to_string(),
            root: link.to_string(),
        });
    };
    up.truncate(n);
    up.reverse();
    Ok(up)
}

fn type_name(t: &JointType) -> &'static str {
    match t {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

fn motion_of(t: &JointType) -> Option<Motion> {
    match t {
        JointType::Revolute | JointType::Continuous => Some(Motion::Rotate),
        JointType::Prismatic => Some(Motion::Slide),
        _ => None,
    }
}

fn non_finite(j: &Joint, field: &str, values: &[f64]) -> Result<(), UrdfError> {
    if values.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    Err(UrdfError::NonFinite {
        joint: j.name.clone(),
        field: field.to_string(),
        values: values.to_vec(),
    })
}

/// The checks every joint on the chain passes: a supported type, finite numbers, a
/// usable axis. (Limits are checked for state joints only: a mimic's are not used.)
fn check_joint(j: &Joint) -> Result<(), UrdfError> {
    match j.joint_type {
        JointType::Floating | JointType::Planar | JointType::Spherical => {
            return Err(UrdfError::UnsupportedJoint {
                joint: j.name.clone(),
                kind: type_name(&j.joint_type).to_string(),
            })
        }
        JointType::Fixed => {}
        JointType::Revolute | JointType::Continuous | JointType::Prismatic => {
            non_finite(j, "axis", &j.axis.xyz.0)?;
            // Finite here, so the norm is a number.
            if norm(j.axis.xyz.0) < MIN_AXIS_NORM {
                return Err(UrdfError::ZeroAxis {
                    joint: j.name.clone(),
                    axis: j.axis.xyz.0,
                });
            }
            if let Some(m) = &j.mimic {
                non_finite(j, "mimic multiplier/offset", &mimic_coefficients(m))?;
            }
        }
    }
    non_finite(j, "origin xyz", &j.origin.xyz.0)?;
    non_finite(j, "origin rpy", &j.origin.rpy.0)
}

fn mimic_coefficients(m: &urdf_rs::Mimic) -> [f64; 2] {
    [m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0)]
}

/// The chain's state joints (moving, not mimics), base to tip.
fn state_joints(path: &[&Joint], warnings: &mut Vec<String>) -> Result<Vec<JointInfo>, UrdfError> {
    let mut out = Vec::new();
    for j in path {
        if j.mimic.is_none() && motion_of(&j.joint_type).is_some() {
            out.push(joint_info(j, warnings)?);
        }
    }
    Ok(out)
}

fn joint_info(j: &Joint, warnings: &mut Vec<String>) -> Result<JointInfo, UrdfError> {
    let l = &j.limit;
    let kind = match j.joint_type {
        JointType::Continuous => JointKind::Continuous,
        JointType::Prismatic => JointKind::Prismatic,
        _ => JointKind::Revolute,
    };
    let (lower, upper) = if kind == JointKind::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        // urdf-rs gives a missing <limit> as its all-zero default.
        if *l == urdf_rs::JointLimit::default() {
            return Err(UrdfError::MissingLimit {
                joint: j.name.clone(),
                kind: type_name(&j.joint_type).to_string(),
            });
        }
        if l.lower.is_nan() || l.upper.is_nan() {
            non_finite(j, "limit lower/upper", &[l.lower, l.upper])?;
        }
        // ±inf is how URDF 1.2 says "no bound"; only the wrong-way infinities are errors.
        if l.lower > l.upper || l.lower == f64::INFINITY || l.upper == f64::NEG_INFINITY {
            return Err(UrdfError::BadLimits {
                joint: j.name.clone(),
                lower: l.lower,
                upper: l.upper,
            });
        }
        (l.lower, l.upper)
    };
    if l.velocity.is_nan() {
        non_finite(j, "limit velocity", &[l.velocity])?;
    }
    let max_speed = if l.velocity > 0.0 && l.velocity.is_finite() {
        l.velocity
    } else {
        warnings.push(format!(
            "joint `{}`: <limit velocity> is {} (missing, zero, negative or infinite): its \
             speed is taken as unbounded; the URDF spec asks for a positive velocity limit",
            j.name, l.velocity
        ));
        f64::INFINITY
    };
    Ok(JointInfo {
        name: j.name.clone(),
        kind,
        lower,
        upper,
        max_speed,
    })
}

/// Follows `<mimic>` to a joint without one: (state index, multiplier, offset).
fn resolve_mimic(
    index: &Index<'_>,
    j: &Joint,
    state_of: &HashMap<&str, usize>,
) -> Result<(usize, f64, f64), UrdfError> {
    let (mut m, mut o) = (1.0, 0.0);
    let mut cur = j;
    let mut visited = vec![j.name.clone()];
    while let Some(mimic) = &cur.mimic {
        let Some(&src) = index.joints.get(mimic.joint.as_str()) else {
            return Err(UrdfError::MimicUnknownSource {
                joint: cur.name.clone(),
                source: mimic.joint.clone(),
            });
        };
        // q_cur = mc·q_src + oc, and q_j = m·q_cur + o.
        let [mc, oc] = mimic_coefficients(mimic);
        non_finite(cur, "mimic multiplier/offset", &[mc, oc])?;
        o += m * oc;
        m *= mc;
        if visited.contains(&src.name) {
            visited.push(src.name.clone());
            return Err(UrdfError::MimicCycle { joints: visited });
        }
        visited.push(src.name.clone());
        cur = src;
    }
    if motion_of(&cur.joint_type).is_none() {
        return Err(UrdfError::MimicSourceNotMoving {
            joint: j.name.clone(),
            source: cur.name.clone(),
            kind: type_name(&cur.joint_type).to_string(),
        });
    }
    match state_of.get(cur.name.as_str()) {
        Some(&s) => Ok((s, m, o)),
        None => Err(UrdfError::MimicSourceOffChain {
            joint: j.name.clone(),
            source: cur.name.clone(),
        }),
    }
}

/// The elements, frames and tail. `pending` is the constant transform accumulated since
/// the last element (in its axis-on-z frame): fixed joints fold into it.
fn kinematics(
    index: &Index<'_>,
    path: &[&Joint],
    joints: &[JointInfo],
    tail: Transform,
) -> Result<Kinematics, UrdfError> {
    let state_of: HashMap<&str, usize> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    let mut elements = Vec::new();
    let mut frames = vec![FrameSpec {
        after: 0,
        offset: Transform::IDENTITY,
    }];
    let mut pending = Transform::IDENTITY;
    // State joints are numbered in path order, as `state_joints` lists them.
    let mut next_state = 0;
    for j in path {
        let origin = Transform::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
        if let Some(motion) = motion_of(&j.joint_type) {
            let (state, multiplier, offset) = match j.mimic {
                Some(_) => resolve_mimic(index, j, &state_of)?,
                None => {
                    next_state += 1;
                    (next_state - 1, 1.0, 0.0)
                }
            };
            let axis = j.axis.xyz.0;
            let b = Transform::rotation(crate::math::basis_with_z(scale(axis, 1.0 / norm(axis))));
            elements.push(Element {
                fixed: pending.mul(&origin).mul(&b),
                motion,
                state,
                multiplier,
                offset,
            });
            // The child link's frame is the moved joint frame with the axis put back.
            pending = b.rotation_transposed();
        } else {
            pending = pending.mul(&origin);
        }
        frames.push(FrameSpec {
            after: elements.len(),
            offset: pending,
        });
    }
    Ok(Kinematics {
        n: joints.len(),
        elements,
        tail: pending.mul(&tail),
        frames,
    })
}
