//! Loading plugin libraries: the ABI check, the registry that keeps every library alive
//! for the life of the process, duplicate detection, discovery along a search path, and
//! instance creation with the plugin's code isolated behind status codes.
//!
//! Libraries are never unloaded: every instance holds an `Arc` to its library, and the
//! registry leaks the handles on drop (unloading a Rust cdylib with live thread-locals or
//! statics is a known source of crashes, and a control process has no reason to do it).

use std::collections::BTreeMap;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use fulcrum_plugin_api::abi::{self, AbiHeader, ErrorBuffer, ParamDecl, PluginDescriptor};
use fulcrum_plugin_api::Dimension;
pub use fulcrum_plugin_api::{ParamType, PluginKind};

/// Environment variable with extra plugin folders (`:`-separated, `;` on Windows).
pub const PLUGIN_PATH_ENV: &str = "FULCRUM_PLUGIN_PATH";

/// A parameter value, owned by the host.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    /// A number (SI).
    Number(f64),
    /// A whole number.
    Integer(i64),
    /// A boolean.
    Bool(bool),
    /// A string.
    Text(String),
    /// A list of numbers (SI).
    Vector(Vec<f64>),
    /// A frame of the chain: its index and name.
    Frame(usize, String),
    /// Frames of the chain: their indices (as the ABI's vector) and names.
    Frames(Vec<f64>, Vec<String>),
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Number(x) => write!(f, "{x}"),
            ParamValue::Integer(x) => write!(f, "{x}"),
            ParamValue::Bool(x) => write!(f, "{x}"),
            ParamValue::Text(x) | ParamValue::Frame(_, x) => write!(f, "\"{x}\""),
            ParamValue::Frames(_, names) => {
                let quoted: Vec<String> = names.iter().map(|n| format!("\"{n}\"")).collect();
                write!(f, "[{}]", quoted.join(", "))
            }
            ParamValue::Vector(v) => {
                let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                write!(f, "[{}]", parts.join(", "))
            }
        }
    }
}

/// A declared parameter, copied out of the plugin.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSpec {
    /// Key.
    pub name: String,
    /// One-line doc.
    pub doc: String,
    /// Type.
    pub ty: ParamType,
    /// Dimension of numbers / vector elements.
    pub dimension: Dimension,
    /// Required vector length (0 = any).
    pub len: usize,
    /// Default (None when required).
    pub default: Option<ParamValue>,
    /// Lower bound (SI), and whether it is exclusive.
    pub lower: (f64, bool),
    /// Upper bound (SI), and whether it is exclusive.
    pub upper: (f64, bool),
    /// Allowed text values (empty = any).
    pub choices: Vec<String>,
}

impl ParamSpec {
    /// The SI unit of the parameter (`m`, `rad/s`, ...; empty for pure numbers).
    pub fn unit(&self) -> String {
        if self.dimension == Dimension::NONE {
            String::new()
        } else {
            crate::units::si_unit(self.dimension)
        }
    }
}

/// What a plugin says about itself.
#[derive(Clone, Debug, PartialEq)]
pub struct PluginInfo {
    /// Name scenes use.
    pub name: String,
    /// Kind.
    pub kind: PluginKind,
    /// The plugin's own version.
    pub version: String,
    /// ABI version it was built against.
    pub abi_version: u32,
    /// One-line description.
    pub description: String,
    /// Declared parameters.
    pub params: Vec<ParamSpec>,
    /// File it was loaded from, as given.
    pub path: PathBuf,
}

/// Loading failures; each names the file.
#[derive(Clone, Debug, PartialEq)]
pub enum LoadError {
    /// No file there.
    NotFound {
        /// The path.
        path: PathBuf,
    },
    /// The dynamic loader refused the file.
    NotALibrary {
        /// The path.
        path: PathBuf,
        /// The loader's reason.
        reason: String,
    },
    /// The library has no Fulcrum descriptor.
    MissingSymbol {
        /// The path.
        path: PathBuf,
        /// The missing symbol.
        symbol: String,
    },
    /// The descriptor does not start with the magic.
    BadMagic {
        /// The path.
        path: PathBuf,
    },
    /// Built against another ABI version.
    AbiMismatch {
        /// The path.
        path: PathBuf,
        /// Version in the plugin.
        plugin: u32,
        /// Version of this host.
        host: u32,
    },
    /// The descriptor is malformed (bad UTF-8, unknown kind or type, wrong size).
    BadDescriptor {
        /// The path.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The same plugin is being loaded a second time.
    Duplicate {
        /// Plugin name.
        name: String,
        /// Where it was loaded first.
        first: PathBuf,
        /// The second path.
        second: PathBuf,
        /// True when both paths are the same file (e.g. through a symlink); false for a
        /// copy at another path.
        same_file: bool,
    },
    /// No plugin of that name on the search path.
    UnknownPlugin {
        /// Name asked for.
        name: String,
        /// Folders searched, in order.
        searched: Vec<PathBuf>,
        /// Plugin names found there.
        available: Vec<String>,
    },
    /// A plugin of another kind than the scene needs.
    WrongKind {
        /// Plugin name.
        name: String,
        /// File.
        path: PathBuf,
        /// Kind needed.
        expected: PluginKind,
        /// Kind found.
        found: PluginKind,
    },
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoadError::NotFound { path } => write!(f, "{}: no such file", path.display()),
            LoadError::NotALibrary { path, reason } => {
                write!(f, "{}: not a loadable library: {reason}", path.display())
            }
            LoadError::MissingSymbol { path, symbol } => write!(
                f,
                "{}: not a Fulcrum plugin: symbol `{symbol}` is missing \
                 (a plugin is a struct under `#[plugin(KIND)]`, or calls `export_plugin!`)",
                path.display()
            ),
            LoadError::BadMagic { path } => write!(
                f,
                "{}: `fulcrum_plugin_descriptor` does not start with the Fulcrum magic",
                path.display()
            ),
            LoadError::AbiMismatch { path, plugin, host } => write!(
                f,
                "{}: plugin ABI version {plugin}, this fulcrum speaks ABI version {host}: \
                 rebuild the plugin against fulcrum-plugin-api with ABI {host}",
                path.display()
            ),
            LoadError::BadDescriptor { path, reason } => {
                write!(
                    f,
                    "{}: malformed plugin descriptor: {reason}",
                    path.display()
                )
            }
            LoadError::Duplicate {
                name,
                first,
                second,
                same_file,
            } => {
                if *same_file {
                    write!(
                        f,
                        "plugin `{name}` loaded twice: {} is the same file as {} (a symlink?)",
                        second.display(),
                        first.display()
                    )
                } else {
                    write!(
                        f,
                        "plugin `{name}` loaded twice: {} is a second copy of the plugin \
                         already loaded from {}",
                        second.display(),
                        first.display()
                    )
                }
            }
            LoadError::UnknownPlugin {
                name,
                searched,
                available,
            } => {
                let dirs: Vec<String> = searched.iter().map(|p| p.display().to_string()).collect();
                write!(
                    f,
                    "no plugin named `{name}`; found: {}; searched: {} \
                     (add a folder with `plugin_path` in [scene] or ${PLUGIN_PATH_ENV}, \
                     or give a path to the library)",
                    if available.is_empty() {
                        "none".to_string()
                    } else {
                        available.join(", ")
                    },
                    if dirs.is_empty() {
                        "nothing".to_string()
                    } else {
                        dirs.join(", ")
                    }
                )
            }
            LoadError::WrongKind {
                name,
                path,
                expected,
                found,
            } => write!(
                f,
                "plugin `{name}` ({}) is a {found} plugin, a {expected} plugin is needed here",
                path.display()
            ),
        }
    }
}

impl std::error::Error for LoadError {}

/// A failure to make a plugin instance: the library is not of the kind asked for, or a call
/// into it (`create`, a set-up call) failed. Robots, tasks and sources share it.
#[derive(Debug, Clone, PartialEq)]
pub enum InstanceError {
    /// Not a plugin of the kind asked for.
    Load(LoadError),
    /// A call into the plugin failed.
    Call(CallError),
}

impl std::fmt::Display for InstanceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InstanceError::Load(e) => e.fmt(f),
            InstanceError::Call(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for InstanceError {}

/// A failed call into a plugin.
#[derive(Clone, Debug, PartialEq)]
pub struct CallError {
    /// Plugin name.
    pub plugin: String,
    /// Library file.
    pub path: PathBuf,
    /// The ABI call (`create`, `evaluate`, ...).
    pub call: &'static str,
    /// The plugin's message.
    pub message: String,
    /// True when the plugin panicked.
    pub panicked: bool,
}

/// A failed plugin call as the engine's error: the call, the message with the plugin's
/// name and file, and whether it panicked (backends, tasks and sources report it so).
impl From<CallError> for fulcrum_core::ModelError {
    fn from(e: CallError) -> Self {
        fulcrum_core::ModelError {
            call: e.call,
            message: e.to_string(),
            panicked: e.panicked,
        }
    }
}

impl std::fmt::Display for CallError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.panicked {
            write!(
                f,
                "plugin `{}` ({}) panicked in `{}`: {}",
                self.plugin,
                self.path.display(),
                self.call,
                self.message
            )
        } else {
            write!(
                f,
                "plugin `{}` ({}): `{}` failed: {}",
                self.plugin,
                self.path.display(),
                self.call,
                self.message
            )
        }
    }
}

impl std::error::Error for CallError {}

/// A loaded library and its checked descriptor. Never unloaded.
pub struct Library {
    /// What the plugin declares.
    pub info: PluginInfo,
    /// Canonical path (symlinks resolved).
    pub canonical: PathBuf,
    descriptor: *const PluginDescriptor,
    // Held only to keep the library mapped; `ManuallyDrop` so it is never closed.
    _lib: std::mem::ManuallyDrop<libloading::Library>,
}

// SAFETY: the descriptor is immutable static data of a library that is never unloaded.
unsafe impl Send for Library {}
// SAFETY: as above; all access to it is read-only.
unsafe impl Sync for Library {}

/// Size of the error buffer handed to plugins.
const ERROR_CAP: usize = 2048;

/// A reusable host-owned error buffer.
pub struct ErrorSlot {
    bytes: Vec<u8>,
    raw: ErrorBuffer,
}

impl Default for ErrorSlot {
    fn default() -> Self {
        ErrorSlot {
            bytes: vec![0; ERROR_CAP],
            raw: ErrorBuffer {
                ptr: std::ptr::null_mut(),
                cap: 0,
                len: 0,
            },
        }
    }
}

impl ErrorSlot {
    /// A raw buffer for one call (no allocation).
    pub fn raw(&mut self) -> *mut ErrorBuffer {
        self.raw = ErrorBuffer {
            ptr: self.bytes.as_mut_ptr(),
            cap: self.bytes.len(),
            len: 0,
        };
        &mut self.raw
    }
    /// The message written by the last call.
    pub fn message(&self) -> String {
        let n = self.raw.len.min(self.bytes.len());
        String::from_utf8_lossy(&self.bytes[..n]).into_owned()
    }
}

impl Library {
    /// The raw descriptor.
    pub fn descriptor(&self) -> &PluginDescriptor {
        // SAFETY: checked at load; the library is never unloaded.
        unsafe { &*self.descriptor }
    }

    /// Turns a status into a `CallError` naming this plugin.
    pub fn check(&self, status: i32, call: &'static str, err: &ErrorSlot) -> Result<(), CallError> {
        match status {
            abi::STATUS_OK => Ok(()),
            s => Err(CallError {
                plugin: self.info.name.clone(),
                path: self.info.path.clone(),
                call,
                message: {
                    let m = err.message();
                    if m.is_empty() {
                        format!("status {s} without a message")
                    } else {
                        m
                    }
                },
                panicked: s == abi::STATUS_PANIC,
            }),
        }
    }

    /// Its kind, or the error of a library of another one (a scene naming a task plugin
    /// as its backend).
    pub fn expect_kind(&self, expected: PluginKind) -> Result<(), LoadError> {
        if self.info.kind == expected {
            return Ok(());
        }
        Err(LoadError::WrongKind {
            name: self.info.name.clone(),
            path: self.info.path.clone(),
            expected,
            found: self.info.kind,
        })
    }

    /// An instance of a plugin of kind `kind` from validated values: the one way robots,
    /// tasks and sources are made (backends add their shape's checks).
    pub fn instantiate(
        self: &Arc<Self>,
        kind: PluginKind,
        values: &[ParamValue],
    ) -> Result<Instance, InstanceError> {
        self.expect_kind(kind).map_err(InstanceError::Load)?;
        self.create(values).map_err(InstanceError::Call)
    }

    /// Creates an instance from values in declaration order (already validated).
    pub fn create(self: &Arc<Self>, values: &[ParamValue]) -> Result<Instance, CallError> {
        let raw = raw_values(values);
        let mut err = ErrorSlot::default();
        let mut out: abi::RawInstance = std::ptr::null_mut();
        // SAFETY: `raw` borrows `values`, alive for the call; the descriptor is checked.
        let status =
            unsafe { (self.descriptor().create)(raw.as_ptr(), raw.len(), &mut out, err.raw()) };
        self.check(status, "create", &err)?;
        if out.is_null() {
            return Err(CallError {
                plugin: self.info.name.clone(),
                path: self.info.path.clone(),
                call: "create",
                message: "returned no instance".into(),
                panicked: false,
            });
        }
        Ok(Instance {
            library: Arc::clone(self),
            raw: out,
            poisoned: None,
            err,
        })
    }
}

/// Values in their ABI form (borrowing `values`' strings and vectors).
fn raw_values(values: &[ParamValue]) -> Vec<abi::ParamValue> {
    values
        .iter()
        .map(|v| match v {
            ParamValue::Number(x) => raw_number(*x),
            ParamValue::Integer(x) => raw_number(*x as f64),
            ParamValue::Bool(b) => raw_number(if *b { 1.0 } else { 0.0 }),
            ParamValue::Text(s) => abi::ParamValue {
                text: abi::AbiStr::borrow(s),
                ..raw_number(0.0)
            },
            ParamValue::Frame(i, s) => abi::ParamValue {
                text: abi::AbiStr::borrow(s),
                ..raw_number(*i as f64)
            },
            ParamValue::Vector(v) | ParamValue::Frames(v, _) => abi::ParamValue {
                vector: v.as_ptr(),
                vector_len: v.len(),
                ..raw_number(0.0)
            },
        })
        .collect()
}

fn raw_number(x: f64) -> abi::ParamValue {
    abi::ParamValue {
        number: x,
        text: abi::AbiStr::EMPTY,
        vector: std::ptr::null(),
        vector_len: 0,
    }
}

/// A live plugin instance. Holds its library; destroyed through the plugin on drop.
/// After a panic it is *poisoned*: every later call is refused without entering the
/// plugin, since its state may be broken.
pub struct Instance {
    library: Arc<Library>,
    raw: abi::RawInstance,
    poisoned: Option<&'static str>,
    err: ErrorSlot,
}

// SAFETY: plugin types are `Send` (required by the `Plugin` trait) and an `Instance` is
// used by one thread at a time (`&mut self` on every call).
unsafe impl Send for Instance {}

impl Instance {
    /// The library.
    pub fn library(&self) -> &Arc<Library> {
        &self.library
    }
    /// The raw instance pointer.
    pub fn raw(&self) -> abi::RawInstance {
        self.raw
    }
    /// The kind vtable pointer.
    pub fn vtable(&self) -> *const c_void {
        self.library.descriptor().vtable
    }
    /// Hands the instance a live parameter change: the whole validated set in declaration
    /// order, one value changed. On error the plugin has changed nothing.
    pub fn reconfigure(&mut self, values: &[ParamValue]) -> Result<(), CallError> {
        let raw = raw_values(values);
        let f = self.library.descriptor().reconfigure;
        // SAFETY: `raw` borrows `values`, alive for the call; the instance is live.
        self.call("reconfigure", |i, e| unsafe {
            f(i, raw.as_ptr(), raw.len(), e)
        })
    }
    /// Runs one ABI call: refuses if poisoned, hands the error buffer, checks the status,
    /// and poisons the instance on a panic. Allocates nothing on success.
    pub fn call(
        &mut self,
        call: &'static str,
        f: impl FnOnce(abi::RawInstance, *mut ErrorBuffer) -> i32,
    ) -> Result<(), CallError> {
        if let Some(first) = self.poisoned {
            return Err(CallError {
                plugin: self.library.info.name.clone(),
                path: self.library.info.path.clone(),
                call,
                message: format!("refused: the plugin panicked earlier in `{first}`"),
                panicked: false,
            });
        }
        let status = f(self.raw, self.err.raw());
        let r = self.library.check(status, call, &self.err);
        if let Err(e) = &r {
            if e.panicked {
                self.poisoned = Some(call);
            }
        }
        r
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.poisoned.is_some() {
            // Its state may be broken: leak it rather than run its destructor.
            return;
        }
        let mut err = ErrorSlot::default();
        // SAFETY: created by this library's `create`, destroyed once.
        let status = unsafe { (self.library.descriptor().destroy)(self.raw, err.raw()) };
        if let Err(e) = self.library.check(status, "destroy", &err) {
            // Never a panic (a closed terminal): the warning is all this can do.
            let _ =
                std::io::Write::write_fmt(&mut std::io::stderr(), format_args!("warning: {e}\n"));
        }
    }
}

/// The loader's whole message: libloading's `Display` says only "dlopen failed"; the
/// words of `dlerror` (e.g. "invalid ELF header", "cannot open shared object file",
/// "undefined symbol: …") are in its source.
fn loader_reason(e: &libloading::Error) -> String {
    let mut reason = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        reason = format!("{reason}: {s}");
        source = s.source();
    }
    reason
}

/// Reads and checks a library's descriptor.
///
/// The loader is handed the canonical (absolute) path, never `path` itself: given a bare
/// file name (`libx.so`, no `/`), `dlopen` searches the system library path
/// (LD_LIBRARY_PATH, the ld.so cache) instead of the folder the name was meant in, and
/// would load some other library of that name.
pub fn open_library(path: &Path) -> Result<Library, LoadError> {
    // What the path is, before dlopen reads it: a directory or a device (`/dev/zero`)
    // is no library, and "no such file" would send the user looking in the wrong place.
    match std::fs::metadata(path) {
        Err(_) => {
            return Err(LoadError::NotFound {
                path: path.to_path_buf(),
            })
        }
        Ok(m) if !m.is_file() => {
            return Err(LoadError::NotALibrary {
                path: path.to_path_buf(),
                reason: format!(
                    "{}, not a library file",
                    fulcrum_types::file::kind(&m.file_type())
                ),
            })
        }
        Ok(_) => {}
    }
    let canonical = std::fs::canonicalize(path).map_err(|_| LoadError::NotFound {
        path: path.to_path_buf(),
    })?;
    // SAFETY: loading a library runs its initialisers: this is the trust boundary
    // (docs/plugin-abi.md, "Trust"). Only a file the scene names, or a file of the plugin
    // naming scheme in a folder of the search path, gets here.
    let lib =
        unsafe { libloading::Library::new(&canonical) }.map_err(|e| LoadError::NotALibrary {
            path: path.to_path_buf(),
            reason: loader_reason(&e),
        })?;
    // SAFETY: the symbol, if present, is the address of the descriptor static.
    let sym = unsafe { lib.get::<*const AbiHeader>(abi::DESCRIPTOR_SYMBOL) };
    let header_ptr: *const AbiHeader = match sym {
        // For a data symbol, the symbol's value is the address of the static.
        Ok(s) => *s,
        Err(_) => {
            std::mem::forget(lib);
            return Err(LoadError::MissingSymbol {
                path: path.to_path_buf(),
                symbol: "fulcrum_plugin_descriptor".into(),
            });
        }
    };
    let bad = |reason: String| LoadError::BadDescriptor {
        path: path.to_path_buf(),
        reason,
    };
    // SAFETY: only the fixed-layout header is read before the checks.
    let header = unsafe { std::ptr::read_unaligned(header_ptr) };
    if header.magic != abi::MAGIC {
        std::mem::forget(lib);
        return Err(LoadError::BadMagic {
            path: path.to_path_buf(),
        });
    }
    if header.abi_version != abi::ABI_VERSION {
        std::mem::forget(lib);
        return Err(LoadError::AbiMismatch {
            path: path.to_path_buf(),
            plugin: header.abi_version,
            host: abi::ABI_VERSION,
        });
    }
    if header.descriptor_size as usize != std::mem::size_of::<PluginDescriptor>() {
        std::mem::forget(lib);
        return Err(bad(format!(
            "descriptor size {} bytes, expected {}",
            header.descriptor_size,
            std::mem::size_of::<PluginDescriptor>()
        )));
    }
    let descriptor = header_ptr as *const PluginDescriptor;
    // SAFETY: magic, version and size match this host's layout.
    let d = unsafe { &*descriptor };
    let info = match read_info(d, path) {
        Ok(i) => i,
        Err(reason) => {
            std::mem::forget(lib);
            return Err(bad(reason));
        }
    };
    Ok(Library {
        info,
        canonical,
        descriptor,
        _lib: std::mem::ManuallyDrop::new(lib),
    })
}

fn s(a: &abi::AbiStr, what: &str) -> Result<String, String> {
    // SAFETY: strings of a checked descriptor point into the library's statics.
    unsafe { a.as_str() }
        .map(str::to_string)
        .map_err(|e| format!("{what} is not UTF-8: {e}"))
}

fn read_info(d: &PluginDescriptor, path: &Path) -> Result<PluginInfo, String> {
    let kind = PluginKind::try_from(d.kind).map_err(|e| e.to_string())?;
    let name = s(&d.name, "name")?;
    if name.is_empty() {
        return Err("empty plugin name".into());
    }
    if d.vtable.is_null() {
        return Err("no vtable".into());
    }
    let decls: &[ParamDecl] = if d.n_params == 0 {
        &[]
    } else {
        // SAFETY: the descriptor's parameter array lives in the library's statics.
        unsafe { std::slice::from_raw_parts(d.params, d.n_params) }
    };
    let mut params = Vec::new();
    for p in decls {
        let pname = s(&p.name, "parameter name")?;
        let ty = ParamType::try_from(p.ty).map_err(|e| format!("parameter `{pname}`: {e}"))?;
        let default = if p.required != 0 {
            None
        } else {
            Some(match ty {
                ParamType::Number => ParamValue::Number(p.default_number),
                ParamType::Integer => ParamValue::Integer(p.default_number as i64),
                ParamType::Bool => ParamValue::Bool(p.default_number != 0.0),
                ParamType::Text | ParamType::File => {
                    ParamValue::Text(s(&p.default_text, "default")?)
                }
                // Resolved against the chain when the scene is validated.
                ParamType::Frame => ParamValue::Frame(usize::MAX, s(&p.default_text, "default")?),
                // A frame list has no default: the scene names its frames.
                ParamType::Frames => ParamValue::Frames(Vec::new(), Vec::new()),
                ParamType::Vector => ParamValue::Vector(if p.default_vector_len == 0 {
                    Vec::new()
                } else {
                    // SAFETY: static default array of the library.
                    unsafe { std::slice::from_raw_parts(p.default_vector, p.default_vector_len) }
                        .to_vec()
                }),
            })
        };
        let choices = s(&p.choices, "choices")?;
        params.push(ParamSpec {
            name: pname,
            doc: s(&p.doc, "doc")?,
            ty,
            dimension: p.dimension,
            len: p.len as usize,
            default,
            lower: (p.lower, p.lower_open != 0),
            upper: (p.upper, p.upper_open != 0),
            choices: if choices.is_empty() {
                Vec::new()
            } else {
                choices.split('|').map(str::to_string).collect()
            },
        });
    }
    Ok(PluginInfo {
        name,
        kind,
        version: s(&d.version, "version")?,
        abi_version: d.header.abi_version,
        description: s(&d.description, "description")?,
        params,
        path: path.to_path_buf(),
    })
}

/// A file found during discovery.
pub enum Discovered {
    /// A loadable plugin.
    Plugin(Arc<Library>),
    /// A library that could not be used as a plugin, and why.
    Skipped(LoadError),
}

/// Is this file name a dynamic library of this platform?
pub fn is_library_name(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e == std::env::consts::DLL_EXTENSION)
}

/// The stems a plugin library's file name starts with (after the platform's `lib`):
/// `libfulcrum_task_my_fixture.so` is the crate `fulcrum-task-my-fixture`. Discovery opens
/// only such files; any other library in a search folder is never loaded (loading runs
/// its constructors).
pub const PLUGIN_FILE_STEMS: [&str; 5] = [
    "fulcrum_plugin_",
    "fulcrum_robot_",
    "fulcrum_task_",
    "fulcrum_backend_",
    "fulcrum_source_",
];

/// Does this file name follow the plugin naming scheme: the platform's library prefix and
/// suffix around `fulcrum_{plugin,robot,task,backend,source}_NAME`?
pub fn is_plugin_file_name(p: &Path) -> bool {
    let Some(name) = p.file_name().and_then(|n| n.to_str()) else {
        return false;
    };
    let Some(stem) = name
        .strip_prefix(std::env::consts::DLL_PREFIX)
        .and_then(|n| n.strip_suffix(std::env::consts::DLL_SUFFIX))
    else {
        return false;
    };
    PLUGIN_FILE_STEMS
        .iter()
        .any(|s| stem.len() > s.len() && stem.starts_with(s))
}

/// Every library loaded in this process, by canonical path and by plugin name.
#[derive(Default)]
pub struct Registry {
    by_path: BTreeMap<PathBuf, Arc<Library>>,
    by_name: BTreeMap<String, Arc<Library>>,
    /// Discovery results per canonical path (so a folder is scanned once).
    probed: BTreeMap<PathBuf, Result<Arc<Library>, LoadError>>,
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Loads `path` as a new plugin. A second load of the same file (through any path) or
    /// of another file declaring an already-loaded plugin name is refused.
    pub fn load(&mut self, path: &Path) -> Result<Arc<Library>, LoadError> {
        let canonical = std::fs::canonicalize(path).map_err(|_| LoadError::NotFound {
            path: path.to_path_buf(),
        })?;
        if let Some(lib) = self.by_path.get(&canonical) {
            return Err(LoadError::Duplicate {
                name: lib.info.name.clone(),
                first: lib.info.path.clone(),
                second: path.to_path_buf(),
                same_file: true,
            });
        }
        let lib = match self.probed.get(&canonical) {
            Some(Ok(l)) => Arc::clone(l),
            Some(Err(e)) => return Err(e.clone()),
            None => {
                let r = open_library(path).map(Arc::new);
                self.probed.insert(canonical.clone(), r.clone());
                r?
            }
        };
        self.register(lib, path)
    }

    fn register(&mut self, lib: Arc<Library>, path: &Path) -> Result<Arc<Library>, LoadError> {
        if let Some(first) = self.by_name.get(&lib.info.name) {
            return Err(LoadError::Duplicate {
                name: lib.info.name.clone(),
                first: first.info.path.clone(),
                second: path.to_path_buf(),
                same_file: first.canonical == lib.canonical,
            });
        }
        self.by_path.insert(lib.canonical.clone(), Arc::clone(&lib));
        self.by_name.insert(lib.info.name.clone(), Arc::clone(&lib));
        Ok(lib)
    }

    /// The plugin a scene asks for: `spec` is a path (contains a `/` or ends with the
    /// library extension; relative to `base_dir`) or a name looked up along `search`.
    /// Asking again for the same plugin (same name, or same path) returns the loaded one;
    /// a different file for an already-loaded name is a [`LoadError::Duplicate`].
    pub fn resolve(
        &mut self,
        spec: &str,
        base_dir: &Path,
        search: &[PathBuf],
    ) -> Result<Arc<Library>, LoadError> {
        let as_path = Path::new(spec);
        if spec.contains('/') || spec.contains('\\') || is_library_name(as_path) {
            let path = if as_path.is_absolute() {
                as_path.to_path_buf()
            } else {
                base_dir.join(as_path)
            };
            let canonical = std::fs::canonicalize(&path)
                .map_err(|_| LoadError::NotFound { path: path.clone() })?;
            if let Some(lib) = self.by_path.get(&canonical) {
                if lib.info.path == path {
                    return Ok(Arc::clone(lib));
                }
                return Err(LoadError::Duplicate {
                    name: lib.info.name.clone(),
                    first: lib.info.path.clone(),
                    second: path,
                    same_file: true,
                });
            }
            return self.load(&path);
        }
        if let Some(lib) = self.by_name.get(spec) {
            return Ok(Arc::clone(lib));
        }
        let mut available = Vec::new();
        for found in self.discover(search) {
            if let Discovered::Plugin(lib) = found {
                if lib.info.name == spec {
                    let path = lib.info.path.clone();
                    return self.register(lib, &path);
                }
                available.push(lib.info.name.clone());
            }
        }
        available.sort();
        available.dedup();
        Err(LoadError::UnknownPlugin {
            name: spec.to_string(),
            searched: search.to_vec(),
            available,
        })
    }

    /// Opens every library of the plugin naming scheme ([`is_plugin_file_name`]) in
    /// `dirs` (in order, each folder sorted by file name) and reports what it found.
    /// Other files are not opened. Does not register anything.
    pub fn discover(&mut self, dirs: &[PathBuf]) -> Vec<Discovered> {
        let mut out = Vec::new();
        for dir in dirs {
            let Ok(entries) = std::fs::read_dir(dir) else {
                continue;
            };
            let mut files: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && is_plugin_file_name(p))
                .collect();
            files.sort();
            for f in files {
                let canonical = std::fs::canonicalize(&f).unwrap_or_else(|_| f.clone());
                let r = match self.probed.get(&canonical) {
                    Some(r) => r.clone(),
                    None => {
                        let r = open_library(&f).map(Arc::new);
                        self.probed.insert(canonical, r.clone());
                        r
                    }
                };
                out.push(match r {
                    Ok(l) => Discovered::Plugin(l),
                    Err(e) => Discovered::Skipped(e),
                });
            }
        }
        out
    }

    /// Plugins registered so far.
    pub fn loaded(&self) -> impl Iterator<Item = &Arc<Library>> {
        self.by_name.values()
    }
}

/// The default search path: `extra` (e.g. from the scene), then `$FULCRUM_PLUGIN_PATH`,
/// then the folder of the running executable (so a workspace build finds its own
/// plugins next to `target/*/fulcrum`).
pub fn default_search_path(extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = extra.to_vec();
    if let Some(v) = std::env::var_os(PLUGIN_PATH_ENV) {
        dirs.extend(std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()));
    }
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            dirs.push(dir.to_path_buf());
        }
    }
    let mut seen = Vec::new();
    dirs.retain(|d| {
        let key = std::fs::canonicalize(d).unwrap_or_else(|_| d.clone());
        if seen.contains(&key) {
            false
        } else {
            seen.push(key);
            true
        }
    });
    dirs
}
