//! The loader's contract: the ABI check comes first and names the file and both versions;
//! panics become errors naming the plugin and the call while the host goes on; missing
//! symbols, non-libraries, duplicate loads and unknown names are reported clearly.

use std::path::PathBuf;

use fulcrum_core::{RobotEval, RobotModel};
use fulcrum_host::loader::{LoadError, ParamValue, Registry};
use fulcrum_host::robot::{PluginRobot, RobotError};
use fulcrum_tests::{assemble_text, build_dir, fixture_dir, lib_name, temp_dir};

fn fixture(name: &str) -> PathBuf {
    fixture_dir().join(lib_name(&format!("fixture_{name}")))
}

fn plugin(name: &str) -> PathBuf {
    build_dir().join(lib_name(&format!("fulcrum_robot_{name}")))
}

#[test]
fn another_abi_version_is_refused_with_both_versions_and_the_file() {
    let path = fixture("bad_abi");
    let err = Registry::new().load(&path).err().expect("must be refused");
    assert_eq!(
        err,
        LoadError::AbiMismatch {
            path: path.clone(),
            plugin: 999,
            host: fulcrum_plugin_api::ABI_VERSION
        }
    );
    let msg = err.to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("ABI version 999"), "{msg}");
    assert!(
        msg.contains(&format!("ABI version {}", fulcrum_plugin_api::ABI_VERSION)),
        "{msg}"
    );
}

#[test]
fn a_panic_is_reported_by_plugin_and_call_and_the_host_goes_on() {
    let mut reg = Registry::new();
    let lib = reg.load(&fixture("panicky")).unwrap();
    let mut robot = PluginRobot::new(&lib, &[ParamValue::Text("evaluate".into())]).unwrap();
    let mut out = RobotEval::new(1, 0);
    let err = robot.evaluate(&[0.5], &mut out).unwrap_err();
    assert!(err.panicked);
    assert!(err.message.contains("plugin `panicky`"), "{}", err.message);
    assert!(
        err.message.contains("panicked in `evaluate`"),
        "{}",
        err.message
    );
    assert!(
        err.message
            .contains("deliberate panic in evaluate at q = [0.5]"),
        "{}",
        err.message
    );
    // The instance is poisoned: refused without entering the plugin again.
    let again = robot.evaluate(&[0.5], &mut out).unwrap_err();
    assert!(!again.panicked);
    assert!(
        again.message.contains("panicked earlier in `evaluate`"),
        "{}",
        again.message
    );
    // The host and the library are fine: a new instance works.
    let mut good = PluginRobot::new(&lib, &[ParamValue::Text("never".into())]).unwrap();
    good.evaluate(&[0.25], &mut out).unwrap();
    assert_eq!(out.pose[12], 0.25);
    // A plain error is an error, not a panic, and does not poison.
    let mut erring = PluginRobot::new(&lib, &[ParamValue::Text("error".into())]).unwrap();
    let e = erring.evaluate(&[0.0], &mut out).unwrap_err();
    assert!(
        !e.panicked && e.message.contains("deliberate error"),
        "{}",
        e.message
    );
    let e2 = erring.evaluate(&[0.0], &mut out).unwrap_err();
    assert!(e2.message.contains("deliberate error"), "{}", e2.message);
    // A panic in create.
    let Err(RobotError::Call(c)) = PluginRobot::new(&lib, &[ParamValue::Text("create".into())])
    else {
        panic!("create must fail");
    };
    assert!(
        c.panicked && c.call == "create" && c.plugin == "panicky",
        "{c}"
    );
    assert!(c.to_string().contains("deliberate panic in create"), "{c}");
}

#[test]
fn a_panic_through_a_scene_is_located_in_the_scene() {
    let path = fixture("panicky");
    let scene = format!(
        "[[robot]]\nplugin = \"{}\"\nparameters = {{ panic_in = \"create\" }}\n",
        path.display()
    );
    let err = assemble_text("scene_panic", &scene).err().unwrap();
    assert!(err.contains("scene_panic.toml:2:10"), "{err}");
    assert!(
        err.contains("plugin `panicky`") && err.contains("panicked in `create`"),
        "{err}"
    );
}

/// A library in use is never unloaded, and one no longer in use neither: an instance keeps
/// working after its registry and every handle to its library are gone, and the library is
/// still mapped after the instance is gone too (`/proc/self/maps`). Unloading a Rust cdylib
/// with live thread-locals or statics crashes later, somewhere else (loader.rs).
#[test]
fn a_library_is_never_unloaded_while_in_use_or_after() {
    let path = fixture("panicky").canonicalize().unwrap();
    let mut robot = {
        let mut reg = Registry::new();
        let lib = reg.load(&path).unwrap();
        PluginRobot::new(&lib, &[ParamValue::Text("never".into())]).unwrap()
        // `lib` and `reg` dropped here.
    };
    let mut out = RobotEval::new(1, 0);
    robot.evaluate(&[0.25], &mut out).unwrap();
    assert_eq!(out.pose[12], 0.25, "the instance after its registry");
    drop(robot);
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    assert!(
        maps.contains(&path.display().to_string()),
        "{} was unmapped",
        path.display()
    );
}

#[test]
fn a_library_without_the_descriptor_is_not_a_plugin() {
    let path = fixture("no_symbol");
    let err = Registry::new().load(&path).err().unwrap();
    assert!(
        matches!(&err, LoadError::MissingSymbol { symbol, .. } if symbol == "fulcrum_plugin_descriptor"),
        "{err}"
    );
    assert!(err.to_string().contains(&path.display().to_string()));
}

#[test]
fn a_file_that_is_not_a_library_is_refused() {
    let dir = temp_dir("notalib");
    let path = dir.join(lib_name("fake"));
    std::fs::write(&path, "this is not an ELF file\n").unwrap();
    let err = Registry::new().load(&path).err().unwrap();
    assert!(matches!(err, LoadError::NotALibrary { .. }), "{err}");
    assert!(err.to_string().contains("not a loadable library"), "{err}");
    let missing = dir.join(lib_name("absent"));
    assert!(matches!(
        Registry::new().load(&missing),
        Err(LoadError::NotFound { .. })
    ));
}

#[test]
fn loading_twice_through_a_symlink_or_a_copy_is_detected() {
    let dir = temp_dir("dup");
    let original = plugin("slu");
    let link = dir.join(lib_name("slu_link"));
    std::os::unix::fs::symlink(&original, &link).unwrap();
    let copy = dir.join(lib_name("slu_copy"));
    std::fs::copy(&original, &copy).unwrap();

    let mut reg = Registry::new();
    reg.load(&original).unwrap();
    let e = reg.load(&original).err().unwrap();
    assert!(
        matches!(
            &e,
            LoadError::Duplicate {
                same_file: true,
                ..
            }
        ),
        "{e}"
    );
    let e = reg.load(&link).err().unwrap();
    assert!(
        matches!(&e, LoadError::Duplicate { name, same_file: true, .. } if name == "slu"),
        "{e}"
    );
    assert!(e.to_string().contains("same file"), "{e}");
    let e = reg.load(&copy).err().unwrap();
    assert!(
        matches!(
            &e,
            LoadError::Duplicate {
                same_file: false,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("second copy"), "{e}");

    // In a scene: the same plugin by name twice is one library (no error), but a copy
    // under another path is reported at its line.
    let ok =
        "[[robot]]\nname = \"a\"\nplugin = \"slu\"\n[[robot]]\nname = \"b\"\nplugin = \"slu\"\n";
    assemble_text("dup_ok", ok).unwrap();
    let bad = format!(
        "[[robot]]\nname = \"a\"\nplugin = \"slu\"\n[[robot]]\nname = \"b\"\nplugin = \"{}\"\n",
        copy.display()
    );
    let err = assemble_text("dup_bad", &bad).err().unwrap();
    assert!(
        err.contains("dup_bad.toml:6:10") && err.contains("loaded twice"),
        "{err}"
    );
}

#[test]
fn an_unknown_name_lists_the_plugins_found() {
    let mut reg = Registry::new();
    let e = reg
        .resolve("snake", &std::env::temp_dir(), &[build_dir()])
        .err()
        .unwrap();
    let LoadError::UnknownPlugin { available, .. } = &e else {
        panic!("{e}")
    };
    for n in ["lars", "rigid_tool", "slu"] {
        assert!(available.iter().any(|a| a == n), "{available:?}");
    }
    let msg = e.to_string();
    assert!(msg.contains("no plugin named `snake`; found: "), "{msg}");
    for n in ["lars", "rigid_tool", "slu", "suture"] {
        assert!(msg.contains(n), "{n} not listed: {msg}");
    }
}

/// A copy of a real plugin (`rigid_tool`) in `dir` named `name`, its descriptor header (the
/// magic, the ABI version, the descriptor's size: 16 bytes found once in the file) changed
/// by `patch`. The loader reads these before anything else of the descriptor.
fn patched_plugin(dir: &std::path::Path, name: &str, patch: impl Fn(&mut [u8])) -> PathBuf {
    use fulcrum_plugin_api::abi::{PluginDescriptor, ABI_VERSION, MAGIC};
    let mut header = MAGIC.to_vec();
    header.extend_from_slice(&ABI_VERSION.to_le_bytes());
    header.extend_from_slice(&(std::mem::size_of::<PluginDescriptor>() as u32).to_le_bytes());
    let mut bytes = std::fs::read(plugin("rigid_tool")).unwrap();
    let at: Vec<usize> = bytes
        .windows(header.len())
        .enumerate()
        .filter(|(_, w)| *w == header.as_slice())
        .map(|(i, _)| i)
        .collect();
    assert_eq!(at.len(), 1, "the descriptor header is not once in the file");
    patch(&mut bytes[at[0]..at[0] + header.len()]);
    let path = dir.join(lib_name(&format!("fulcrum_robot_{name}")));
    std::fs::write(&path, bytes).unwrap();
    path
}

/// The two guards of the header besides the version: a descriptor that does not start with
/// the magic, and one whose size is not this host's, are refused naming the file (and the
/// sizes), before any other field is read; the same file unpatched loads (so it is the
/// patch that is refused). In a scene, the refusal is located at the plugin's key.
#[test]
fn a_wrong_magic_or_descriptor_size_is_refused_naming_the_file() {
    let dir = temp_dir("bad_header");
    let intact = patched_plugin(&dir, "intact", |_| {});
    let lib = Registry::new()
        .load(&intact)
        .expect("the unpatched copy loads");
    assert_eq!(lib.info.name, "rigid_tool");

    let bad_magic = patched_plugin(&dir, "bad_magic", |h| h[0..8].copy_from_slice(b"FULCRUX\0"));
    let err = Registry::new()
        .load(&bad_magic)
        .err()
        .expect("a wrong magic is refused");
    assert_eq!(
        err,
        LoadError::BadMagic {
            path: bad_magic.clone()
        }
    );
    let msg = err.to_string();
    assert!(
        msg.contains(&bad_magic.display().to_string()) && msg.contains("Fulcrum magic"),
        "{msg}"
    );

    let size = std::mem::size_of::<fulcrum_plugin_api::abi::PluginDescriptor>();
    let bad_size = patched_plugin(&dir, "bad_size", |h| {
        h[12..16].copy_from_slice(&(size as u32 + 8).to_le_bytes())
    });
    let err = Registry::new()
        .load(&bad_size)
        .err()
        .expect("a wrong size is refused");
    let msg = err.to_string();
    assert!(
        matches!(&err, LoadError::BadDescriptor { path, .. } if *path == bad_size),
        "{err:?}"
    );
    assert!(
        msg.contains(&bad_size.display().to_string())
            && msg.contains(&format!(
                "descriptor size {} bytes, expected {size}",
                size + 8
            )),
        "{msg}"
    );

    // Through a scene: refused at the plugin's key, with the loader's words.
    let scene = format!(
        "[[robot]]\nplugin = \"lars\"\n[[robot]]\nplugin = \"{}\"\n",
        bad_size.display()
    );
    let err = assemble_text("bad_size_scene", &scene).err().unwrap();
    assert!(
        err.contains("bad_size_scene.toml:4:10") && err.contains("descriptor size"),
        "{err}"
    );
}
