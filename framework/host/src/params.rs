//! A scene's parameter tables validated against a plugin's declarations: each value read
//! in its declared type and unit (SI inside), checked against its bounds and, for frames,
//! against the chain's frames, for a plugin's creation ([`crate::assemble`]) and for a live
//! change of a running task ([`crate::task`]) alike: one rule for both.

use std::ops::Range;

use fulcrum_core::Motion;

use crate::diag::Diagnostic;
use crate::loader::{ParamSpec, ParamType, ParamValue};
use crate::scene::{quantity, quantity_list, Source, Value, ValueKind};

/// Formats a coordinate value in SI and, where it reads better, in mm or deg
/// ([`Motion::show`], which the runtime's messages use too).
pub fn fmt_coord(v: f64, motion: Motion) -> String {
    motion.show(v)
}

fn bounds_text(spec: &ParamSpec) -> Option<String> {
    let unit = spec.unit();
    let (lo, lo_open) = spec.lower;
    let (hi, hi_open) = spec.upper;
    let mut parts = Vec::new();
    if lo.is_finite() {
        parts.push(format!("{} {lo} {unit}", if lo_open { ">" } else { "≥" }));
    }
    if hi.is_finite() {
        parts.push(format!("{} {hi} {unit}", if hi_open { "<" } else { "≤" }));
    }
    if parts.is_empty() {
        None
    } else {
        Some(parts.join(" and "))
    }
}

fn check_bounds(
    src: &Source,
    spec: &ParamSpec,
    x: f64,
    span: Range<usize>,
) -> Result<(), Diagnostic> {
    let (lo, lo_open) = spec.lower;
    let (hi, hi_open) = spec.upper;
    let below = if lo_open { x <= lo } else { x < lo };
    let above = if hi_open { x >= hi } else { x > hi };
    if below || above {
        let unit = spec.unit();
        return Err(src.error(
            span,
            format!(
                "`{}` = {} is out of range",
                spec.name,
                format!("{x} {unit}").trim_end()
            ),
            Some(format!(
                "a value {} ({})",
                bounds_text(spec).unwrap_or_default(),
                spec.doc
            )),
        ));
    }
    Ok(())
}

/// Checks a scene's `parameters` entries against a plugin's declarations and returns
/// the values in declaration order (SI, defaults applied).
///
/// `frames` are the chain's frame names, against which frame parameters are resolved;
/// `None` for robots, which are created before the chain exists (a robot plugin that
/// declares a frame parameter is refused).
pub fn validate_params(
    src: &Source,
    info_name: &str,
    specs: &[ParamSpec],
    entries: &[(String, Range<usize>, Value)],
    anchor: Range<usize>,
    frames: Option<&[String]>,
) -> Result<Vec<ParamValue>, Diagnostic> {
    refuse_undeclared(src, info_name, specs, entries)?;
    let chain = FrameLookup {
        src,
        info_name,
        anchor: &anchor,
        frames,
    };
    let mut out = Vec::with_capacity(specs.len());
    for spec in specs {
        let given = entries.iter().find(|(k, _, _)| *k == spec.name);
        let value = match given {
            Some((_, _, v)) => given_value(src, spec, v, &chain)?,
            None => default_value(src, info_name, spec, &chain)?,
        };
        out.push(value);
    }
    Ok(out)
}

/// Refuses the first entry the plugin does not declare, listing the ones it does.
fn refuse_undeclared(
    src: &Source,
    info_name: &str,
    specs: &[ParamSpec],
    entries: &[(String, Range<usize>, Value)],
) -> Result<(), Diagnostic> {
    for (k, span, _) in entries {
        if !specs.iter().any(|s| &s.name == k) {
            let list: Vec<String> = specs
                .iter()
                .map(|s| {
                    let u = s.unit();
                    if u.is_empty() {
                        format!("{} ({})", s.name, s.ty.name())
                    } else {
                        format!("{} ({}, {u})", s.name, s.ty.name())
                    }
                })
                .collect();
            return Err(src.error(
                span.clone(),
                format!("plugin `{info_name}` has no parameter `{k}`"),
                Some(if list.is_empty() {
                    "no parameters (this plugin takes none)".into()
                } else {
                    format!("one of: {}", list.join(", "))
                }),
            ));
        }
    }
    Ok(())
}

/// The chain's frames that frame parameters name, with what a refusal points at: the
/// plugin and its scene entry.
struct FrameLookup<'a> {
    src: &'a Source,
    info_name: &'a str,
    anchor: &'a Range<usize>,
    frames: Option<&'a [String]>,
}

impl FrameLookup<'_> {
    /// The frame `name` of parameter `spec`, written at `span`; `how` says where the
    /// name came from (its default) in the message.
    fn index(
        &self,
        spec: &ParamSpec,
        name: &str,
        span: Range<usize>,
        how: &str,
    ) -> Result<ParamValue, Diagnostic> {
        let Some(frames) = self.frames else {
            return Err(self.src.error(
                self.anchor.clone(),
                format!(
                    "plugin `{}` declares frame parameter `{}`, but a robot is \
                     created before the chain has frames",
                    self.info_name, spec.name
                ),
                Some("frame parameters are for tasks and backends".into()),
            ));
        };
        match frames.iter().position(|f| f == name) {
            Some(i) => Ok(ParamValue::Frame(i, name.to_string())),
            None => Err(self.src.error(
                span,
                format!("`{}`{how}: no frame `{name}` in the chain", spec.name),
                Some(format!("one of: {}", frames.join(", "))),
            )),
        }
    }
}

/// The value of a parameter the scene leaves out: its default (a default frame resolved
/// against the chain), or an error if it has none.
fn default_value(
    src: &Source,
    info_name: &str,
    spec: &ParamSpec,
    chain: &FrameLookup,
) -> Result<ParamValue, Diagnostic> {
    match &spec.default {
        Some(ParamValue::Frame(_, name)) => {
            chain.index(spec, name, chain.anchor.clone(), " (its default)")
        }
        Some(d) => Ok(d.clone()),
        None => Err(src.error(
            chain.anchor.clone(),
            format!(
                "plugin `{info_name}` needs parameter `{}` ({})",
                spec.name, spec.doc
            ),
            Some(format!("`{} = ...` in its `parameters`", spec.name)),
        )),
    }
}

/// The value the scene gives a parameter, read as its declared type.
fn given_value(
    src: &Source,
    spec: &ParamSpec,
    v: &Value,
    chain: &FrameLookup,
) -> Result<ParamValue, Diagnostic> {
    Ok(match spec.ty {
        ParamType::Number => {
            let x = quantity(src, v, &spec.name, spec.dimension)?;
            check_bounds(src, spec, x, v.span.clone())?;
            ParamValue::Number(x)
        }
        ParamType::Integer => integer_value(src, spec, v)?,
        ParamType::Bool => match &v.kind {
            ValueKind::Bool(b) => ParamValue::Bool(*b),
            k => {
                return Err(src.error(
                    v.span.clone(),
                    format!("`{}` must be a boolean, found {}", spec.name, k.type_name()),
                    Some("true or false".into()),
                ))
            }
        },
        ParamType::Text => text_value(src, spec, v)?,
        ParamType::File => file_value(src, spec, v)?,
        ParamType::Frames => frames_value(src, spec, v, chain)?,
        ParamType::Frame => frame_value(src, spec, v, chain)?,
        ParamType::Vector => vector_value(src, spec, v)?,
    })
}

fn integer_value(src: &Source, spec: &ParamSpec, v: &Value) -> Result<ParamValue, Diagnostic> {
    let x = match &v.kind {
        ValueKind::Integer(i) => *i,
        ValueKind::Float(f) if f.fract() == 0.0 && f.abs() < 9e15 => *f as i64,
        k => {
            return Err(src.error(
                v.span.clone(),
                format!(
                    "`{}` must be an integer, found {}",
                    spec.name,
                    k.type_name()
                ),
                Some(format!("a whole number, e.g. `{} = 3`", spec.name)),
            ))
        }
    };
    check_bounds(src, spec, x as f64, v.span.clone())?;
    Ok(ParamValue::Integer(x))
}

fn text_value(src: &Source, spec: &ParamSpec, v: &Value) -> Result<ParamValue, Diagnostic> {
    match &v.kind {
        ValueKind::Str(s) => {
            if !spec.choices.is_empty() && !spec.choices.contains(s) {
                return Err(src.error(
                    v.span.clone(),
                    format!("`{}` = \"{s}\" is not a known choice", spec.name),
                    Some(format!("one of: {}", spec.choices.join(", "))),
                ));
            }
            Ok(ParamValue::Text(s.clone()))
        }
        k => Err(src.error(
            v.span.clone(),
            format!("`{}` must be a string, found {}", spec.name, k.type_name()),
            Some(format!("`{} = \"...\"`", spec.name)),
        )),
    }
}

fn file_value(src: &Source, spec: &ParamSpec, v: &Value) -> Result<ParamValue, Diagnostic> {
    match &v.kind {
        ValueKind::Str(s) => file_param(src, &spec.name, s, v.span.clone()),
        k => Err(src.error(
            v.span.clone(),
            format!(
                "`{}` must be a file name (a string), found {}",
                spec.name,
                k.type_name()
            ),
            Some(format!(
                "`{} = \"robot.urdf\"`, relative to the scene's folder",
                spec.name
            )),
        )),
    }
}

fn frames_value(
    src: &Source,
    spec: &ParamSpec,
    v: &Value,
    chain: &FrameLookup,
) -> Result<ParamValue, Diagnostic> {
    match &v.kind {
        ValueKind::Array(items) if !items.is_empty() => {
            let (mut indices, mut names) = (Vec::new(), Vec::new());
            for item in items {
                let ValueKind::Str(s) = &item.kind else {
                    return Err(src.error(
                        item.span.clone(),
                        format!(
                            "`{}` lists frames: each a frame name (a string), found {}",
                            spec.name,
                            item.kind.type_name()
                        ),
                        Some(format!(
                            "`{} = [\"slu.backbone_0\", \"slu.backbone_1\"]`",
                            spec.name
                        )),
                    ));
                };
                match chain.index(spec, s, item.span.clone(), "")? {
                    ParamValue::Frame(i, name) => {
                        indices.push(i as f64);
                        names.push(name);
                    }
                    // `FrameLookup::index` gives frames only; anything else is refused
                    // rather than trusted.
                    other => {
                        return Err(src.error(
                            item.span.clone(),
                            format!("`{}`: {other} is not a frame", spec.name),
                            None,
                        ))
                    }
                }
            }
            Ok(ParamValue::Frames(indices, names))
        }
        k => Err(src.error(
            v.span.clone(),
            format!(
                "`{}` must be a list of one or more frame names, found {}",
                spec.name,
                k.type_name()
            ),
            Some(format!(
                "`{} = [\"slu.backbone_0\", \"slu.backbone_1\"]`",
                spec.name
            )),
        )),
    }
}

fn frame_value(
    src: &Source,
    spec: &ParamSpec,
    v: &Value,
    chain: &FrameLookup,
) -> Result<ParamValue, Diagnostic> {
    match &v.kind {
        ValueKind::Str(s) => chain.index(spec, s, v.span.clone(), ""),
        k => Err(src.error(
            v.span.clone(),
            format!(
                "`{}` must be a frame name (a string), found {}",
                spec.name,
                k.type_name()
            ),
            Some(match chain.frames {
                Some(f) => format!("one of: {}", f.join(", ")),
                None => format!("`{} = \"gripper\"`", spec.name),
            }),
        )),
    }
}

/// A vector parameter: each element in the declared unit and within the bounds, and of
/// the declared length where one is declared.
fn vector_value(src: &Source, spec: &ParamSpec, v: &Value) -> Result<ParamValue, Diagnostic> {
    let len = (spec.len > 0).then_some(spec.len);
    let xs = quantity_list(src, v, &spec.name, spec.dimension, len)?;
    if let ValueKind::Array(items) = &v.kind {
        for (x, item) in xs.iter().zip(items) {
            check_bounds(src, spec, *x, item.span.clone())?;
        }
    }
    Ok(ParamValue::Vector(xs))
}

/// A file parameter: relative to the scene's folder, a regular file of bounded size (not a
/// folder, a FIFO or a device), passed to the plugin as its absolute path.
fn file_param(
    src: &crate::scene::Source,
    name: &str,
    written: &str,
    span: Range<usize>,
) -> Result<ParamValue, Diagnostic> {
    let folder = src.path.parent().unwrap_or(std::path::Path::new("."));
    let path = folder.join(written);
    let limit = fulcrum_types::file::PARAM_FILE_LIMIT;
    let refuse = |message: String| {
        src.error(
            span.clone(),
            format!("`{name}` = \"{written}\" ({}): {message}", path.display()),
            Some("a regular file, its path relative to the scene's folder".into()),
        )
    };
    fulcrum_types::file::open_regular(&path, limit, "file").map_err(|e| refuse(e.message))?;
    let absolute = std::fs::canonicalize(&path).map_err(|e| refuse(e.to_string()))?;
    let text = absolute
        .to_str()
        .ok_or_else(|| refuse("the path is not UTF-8".into()))?;
    Ok(ParamValue::Text(text.to_string()))
}
