//! The host: loads plugin libraries and checks their ABI ([`loader`]), wraps plugin
//! instances as engine objects ([`robot`]), reads TOML scenes with units and precise error
//! locations ([`scene`], [`units`], [`diag`]), validates parameter tables against a
//! plugin's declarations ([`params`]) and turns a scene into live objects ([`assemble`]).
//!
//! It is the only crate that touches `libloading` and the raw ABI; the core sees plugins
//! through its own traits.

pub mod assemble;
pub mod backend;
pub mod diag;
pub mod loader;
pub mod params;
pub mod robot;
pub mod scene;
pub mod solvers;
pub mod source;
pub mod task;
pub mod units;

pub use assemble::{assemble, Assembled};
pub use diag::Diagnostic;
pub use loader::{CallError, LoadError, PluginInfo, PluginKind, Registry};
pub use scene::{Scene, SceneError};
