//! Reading the host-validated parameters inside a plugin: by field, as `#[plugin]`
//! generates it ([`ParamField`]), or by name for a hand-written `Plugin::create`
//! ([`Params::number`] and the like).

use crate::abi::{ParamDecl, ParamValue};
use crate::{ParamType, PluginError};

/// The parameters of one instance: declarations and values side by side, in declaration
/// order. Values are SI, validated against the declarations, defaults applied.
pub struct Params<'a> {
    decls: &'a [ParamDecl],
    values: &'a [ParamValue],
}

fn type_name(code: u32) -> &'static str {
    ParamType::try_from(code).map_or("unknown", ParamType::name)
}

impl<'a> Params<'a> {
    /// Pairs declarations and values.
    ///
    /// # Safety
    /// Every `AbiStr` and vector pointer in `values` must be valid for `'a`.
    pub unsafe fn new(decls: &'a [ParamDecl], values: &'a [ParamValue]) -> Self {
        Params { decls, values }
    }

    /// The key of parameter `index` (for messages).
    pub fn name_at(&self, index: usize) -> &'a str {
        // SAFETY: declarations point into the plugin's own statics.
        self.decls
            .get(index)
            .map_or("?", |d| unsafe { d.name.as_str() }.unwrap_or("?"))
    }

    fn at(&self, index: usize, ty: ParamType) -> Result<&'a ParamValue, PluginError> {
        let (Some(d), Some(v)) = (self.decls.get(index), self.values.get(index)) else {
            return Err(PluginError::new(format!(
                "parameter {index} is read but only {} are declared",
                self.decls.len()
            )));
        };
        if d.ty != ty.code() {
            return Err(PluginError::new(format!(
                "parameter `{}` is declared as {} but read as {}",
                self.name_at(index),
                type_name(d.ty),
                ty.name()
            )));
        }
        Ok(v)
    }

    fn index(&self, name: &str) -> Result<usize, PluginError> {
        self.decls
            .iter()
            // SAFETY: declarations point into the plugin's own statics.
            .position(|d| unsafe { d.name.as_str() }.unwrap_or("") == name)
            .ok_or_else(|| PluginError::new(format!("parameter `{name}` is read but not declared")))
    }

    /// Number `index`, SI.
    pub fn number_at(&self, index: usize) -> Result<f64, PluginError> {
        Ok(self.at(index, ParamType::Number)?.number)
    }
    /// Integer `index`.
    pub fn integer_at(&self, index: usize) -> Result<i64, PluginError> {
        Ok(self.at(index, ParamType::Integer)?.number as i64)
    }
    /// Boolean `index`.
    pub fn boolean_at(&self, index: usize) -> Result<bool, PluginError> {
        Ok(self.at(index, ParamType::Bool)?.number != 0.0)
    }
    /// Text `index`.
    pub fn text_at(&self, index: usize) -> Result<&'a str, PluginError> {
        let v = self.at(index, ParamType::Text)?;
        // SAFETY: guaranteed by `Params::new`.
        unsafe { v.text.as_str() }
            .map_err(|e| PluginError::new(format!("`{}`: {e}", self.name_at(index))))
    }
    /// Vector `index`, SI.
    pub fn vector_at(&self, index: usize) -> Result<&'a [f64], PluginError> {
        let v = self.at(index, ParamType::Vector)?;
        if v.vector_len == 0 {
            return Ok(&[]);
        }
        // SAFETY: guaranteed by `Params::new`.
        Ok(unsafe { core::slice::from_raw_parts(v.vector, v.vector_len) })
    }
    /// File `index`: its absolute path, resolved and checked by the host.
    pub fn file_at(&self, index: usize) -> Result<std::path::PathBuf, PluginError> {
        let v = self.at(index, ParamType::File)?;
        // SAFETY: the host keeps the text alive for the call.
        let s = unsafe { v.text.as_str() }.map_err(|e| PluginError::new(e.to_string()))?;
        Ok(std::path::PathBuf::from(s))
    }
    /// Frame list `index`, each resolved by the host.
    pub fn frames_at(&self, index: usize) -> Result<Vec<Frame>, PluginError> {
        let v = self.at(index, ParamType::Frames)?;
        let xs = if v.vector_len == 0 || v.vector.is_null() {
            &[][..]
        } else {
            // SAFETY: guaranteed by `Params::new`.
            unsafe { core::slice::from_raw_parts(v.vector, v.vector_len) }
        };
        Ok(xs.iter().map(|&x| Frame { index: x as usize }).collect())
    }
    /// Frame `index`, resolved by the host.
    pub fn frame_at(&self, index: usize) -> Result<Frame, PluginError> {
        let v = self.at(index, ParamType::Frame)?;
        Ok(Frame {
            index: v.number as usize,
        })
    }

    /// A number, SI.
    pub fn number(&self, name: &str) -> Result<f64, PluginError> {
        self.number_at(self.index(name)?)
    }
    /// A whole number.
    pub fn integer(&self, name: &str) -> Result<i64, PluginError> {
        self.integer_at(self.index(name)?)
    }
    /// A boolean.
    pub fn boolean(&self, name: &str) -> Result<bool, PluginError> {
        self.boolean_at(self.index(name)?)
    }
    /// A string.
    pub fn text(&self, name: &str) -> Result<&'a str, PluginError> {
        self.text_at(self.index(name)?)
    }
    /// A list of numbers, SI.
    pub fn vector(&self, name: &str) -> Result<&'a [f64], PluginError> {
        self.vector_at(self.index(name)?)
    }
    /// A frame of the chain.
    pub fn frame(&self, name: &str) -> Result<Frame, PluginError> {
        self.frame_at(self.index(name)?)
    }
}

/// A frame of the composed chain, named in the scene and resolved by the host before the
/// plugin is created: an unknown name is refused at the scene's file:line:col. Index it
/// into a tick's poses and Jacobians (`tick.pose(self.frame)`); its name is
/// `chain.frame_name(frame.index)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Frame {
    /// Position in the chain's frame list.
    pub index: usize,
}

impl From<Frame> for usize {
    fn from(f: Frame) -> usize {
        f.index
    }
}

/// A direction: three numbers, not all zero, normalized to unit length at create (a zero
/// vector is refused with the parameter's name).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Direction(pub [f64; 3]);

impl core::ops::Deref for Direction {
    type Target = [f64; 3];
    fn deref(&self) -> &[f64; 3] {
        &self.0
    }
}

/// A struct of parameters, declared by `#[derive(ParamSet)]`: for a plugin that keeps
/// them apart from its state and writes `impl Plugin` itself
/// (`const PARAMS: &'static [ParamDecl] = MotorParams::DECLS;`, and
/// `MotorParams::read(params)?` in `create`).
pub trait ParamSet: Sized {
    /// One declaration per parameter field, in field order.
    const DECLS: &'static [ParamDecl];
    /// The struct, from the host-validated values (declared in [`ParamSet::DECLS`] order).
    fn read(params: &Params<'_>) -> Result<Self, PluginError>;
}

/// A Rust type a `#[plugin]` field can have: its declaration and how to read its value.
/// Implemented for `f64`, `i64`, `u32`, `u64`, `usize`, `bool`, `String`, `Vec<f64>`,
/// `[f64; N]`, [`Direction`], [`Frame`] and every `#[derive(Choice)]` enum.
pub trait ParamField: Sized {
    /// The declaration of a field of this type: type code, vector length, choices;
    /// `#[plugin]` adds the name, doc, unit, default and bounds.
    const DECL: ParamDecl;
    /// The value of parameter `index`.
    fn read(params: &Params<'_>, index: usize) -> Result<Self, PluginError>;
}

impl ParamField for f64 {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Number);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.number_at(i)
    }
}

impl ParamField for i64 {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Integer);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.integer_at(i)
    }
}

impl ParamField for u32 {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Integer)
        .min(0.0)
        .max(u32::MAX as f64);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        let x = p.integer_at(i)?;
        u32::try_from(x)
            .map_err(|_| PluginError::new(format!("`{}` = {x} is not a u32", p.name_at(i))))
    }
}

impl ParamField for u64 {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Integer).min(0.0);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        let x = p.integer_at(i)?;
        u64::try_from(x)
            .map_err(|_| PluginError::new(format!("`{}` = {x} is not ≥ 0", p.name_at(i))))
    }
}

impl ParamField for usize {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Integer).min(0.0);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        let x = p.integer_at(i)?;
        usize::try_from(x)
            .map_err(|_| PluginError::new(format!("`{}` = {x} is not a count", p.name_at(i))))
    }
}

impl ParamField for bool {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Bool);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.boolean_at(i)
    }
}

impl ParamField for String {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Text);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.text_at(i).map(str::to_string)
    }
}

/// A file parameter: the host gives its absolute path, resolved against the scene's folder
/// and checked to be a regular file (`ParamType::File`).
impl ParamField for std::path::PathBuf {
    const DECL: ParamDecl = ParamDecl::field(ParamType::File);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.file_at(i)
    }
}

impl ParamField for Vec<f64> {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Vector);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.vector_at(i).map(<[f64]>::to_vec)
    }
}

impl<const N: usize> ParamField for [f64; N] {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Vector).len(N as u32);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        let v = p.vector_at(i)?;
        v.try_into().map_err(|_| {
            PluginError::new(format!(
                "`{}` has {} elements, expected {N}",
                p.name_at(i),
                v.len()
            ))
        })
    }
}

impl ParamField for Direction {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Vector).len(3);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        let v = <[f64; 3]>::read(p, i)?;
        let n = crate::geom::norm(&v);
        if n > 0.0 && n.is_finite() {
            Ok(Direction(crate::geom::scale(&v, 1.0 / n)))
        } else {
            Err(PluginError::new(format!(
                "`{}` = {v:?} is not a direction: give a non-zero vector",
                p.name_at(i)
            )))
        }
    }
}

impl ParamField for Vec<Frame> {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Frames);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.frames_at(i)
    }
}

impl ParamField for Frame {
    const DECL: ParamDecl = ParamDecl::field(ParamType::Frame);
    fn read(p: &Params<'_>, i: usize) -> Result<Self, PluginError> {
        p.frame_at(i)
    }
}
