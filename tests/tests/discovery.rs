//! Discovery opens only plugins (issue 11): a library outside the plugin naming scheme in
//! a search folder is never opened (opening runs its constructors), a scene's
//! `plugin = "libx.so"` is the scene folder's file whatever LD_LIBRARY_PATH holds, a file
//! the loader refuses is reported with the loader's reason, frame parameters are resolved
//! at the scene's key, and the plugin vocabulary is defined once.

use std::path::{Path, PathBuf};
use std::process::Command;

use fulcrum_tests::{build_dir, fixture_dir, fulcrum_bin, lib_name, repo_root, temp_dir};

/// `fulcrum ARGS` in `cwd` with extra environment; (exit code, stdout + stderr).
fn fulcrum_in(cwd: &Path, env: &[(&str, &Path)], args: &[&str]) -> (i32, String) {
    let mut c = Command::new(fulcrum_bin());
    c.args(args).current_dir(cwd);
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("run fulcrum");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.code().unwrap_or(-1), text)
}

fn copy(from: &Path, to: &Path) {
    std::fs::copy(from, to)
        .unwrap_or_else(|e| panic!("copy {} → {}: {e}", from.display(), to.display()));
}

const SCENE: &str = r#"
[[robot]]
plugin = "lars"
[[robot]]
plugin = "rigid_tool"
[optimizer]
duration = "50 ms"
[[task]]
plugin = "min_motion"
[[task]]
plugin = "suture"
"#;

#[cfg(target_os = "linux")]
#[test]
fn a_library_outside_the_naming_scheme_is_never_opened() {
    let ctor = fixture_dir().join(lib_name("constructor"));
    assert!(ctor.is_file(), "{} was not built", ctor.display());
    let dir = temp_dir("outside_scheme");
    let folder = dir.join("plugins");
    std::fs::create_dir_all(&folder).unwrap();
    // Three names outside the scheme: any library, a Fulcrum-looking one without a kind,
    // and a kind without a name.
    for name in ["helper", "fulcrum_helpers", "fulcrum_task_"] {
        copy(&ctor, &folder.join(lib_name(name)));
    }
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let mark = dir.join("mark");
    let env = [
        ("FULCRUM_PLUGIN_PATH", folder.as_path()),
        ("FULCRUM_CTOR_MARK", mark.as_path()),
    ];
    let s = scene.display().to_string();
    let out = dir.join("run");
    let o = out.display().to_string();
    for args in [
        vec!["plugins"],
        vec!["check", &s],
        vec!["run", "--no-plots", "--out", &o, &s],
    ] {
        let (code, text) = fulcrum_in(&dir, &env, &args);
        assert_eq!(code, 0, "{args:?}: {text}");
        assert!(
            !mark.exists(),
            "`fulcrum {args:?}` opened a library outside the plugin scheme:\n{text}"
        );
        assert!(
            !text.contains("helper"),
            "{args:?} mentions the library: {text}"
        );
    }

    // The control: under a plugin name the same file is opened (its constructor runs) and
    // refused as not a plugin. So the check above can fail.
    let inside = dir.join("inside");
    std::fs::create_dir_all(&inside).unwrap();
    copy(&ctor, &inside.join(lib_name("fulcrum_task_ctor")));
    let env = [
        ("FULCRUM_PLUGIN_PATH", inside.as_path()),
        ("FULCRUM_CTOR_MARK", mark.as_path()),
    ];
    let (code, text) = fulcrum_in(&dir, &env, &["plugins"]);
    assert_eq!(code, 0, "{text}");
    assert!(
        mark.exists(),
        "the constructor did not run under a plugin name:\n{text}"
    );
    assert!(
        text.contains("fulcrum_task_ctor") && text.contains("not a Fulcrum plugin"),
        "{text}"
    );
}

#[cfg(target_os = "linux")]
#[test]
fn a_bare_file_name_in_a_scene_is_the_scene_folders_file_whatever_ld_library_path_holds() {
    let dir = temp_dir("bare_name");
    let scene_dir = dir.join("scene");
    let decoy_dir = dir.join("decoy");
    std::fs::create_dir_all(&scene_dir).unwrap();
    std::fs::create_dir_all(&decoy_dir).unwrap();
    // The scene folder's libx.so is the twist task; the one on LD_LIBRARY_PATH is another
    // plugin (min_motion), which dlopen would find for the bare name.
    copy(
        &build_dir().join(lib_name("fulcrum_plugin_twist")),
        &scene_dir.join("libx.so"),
    );
    copy(
        &build_dir().join(lib_name("fulcrum_plugin_min_motion")),
        &decoy_dir.join("libx.so"),
    );
    let scene = SCENE.replace("plugin = \"suture\"", "plugin = \"libx.so\"");
    std::fs::write(scene_dir.join("scene.toml"), scene).unwrap();
    let env = [("LD_LIBRARY_PATH", decoy_dir.as_path())];
    // From the scene's folder (the scene's folder is then ""), and from elsewhere.
    for (cwd, arg) in [
        (scene_dir.clone(), "scene.toml".to_string()),
        (dir.clone(), "scene/scene.toml".to_string()),
    ] {
        let (code, text) = fulcrum_in(&cwd, &env, &["check", &arg]);
        assert_eq!(code, 0, "{text}");
        let line = text
            .lines()
            .find(|l| l.contains("libx.so"))
            .unwrap_or_else(|| panic!("no libx.so in:\n{text}"));
        assert!(line.contains("plugin `twist`"), "{line}");
        let decoy = std::fs::canonicalize(decoy_dir.join("libx.so")).unwrap();
        assert!(!text.contains(&decoy.display().to_string()), "{text}");
    }
}

#[test]
fn a_library_the_loader_refuses_is_reported_with_the_loaders_reason() {
    let dir = temp_dir("dlerror");
    let name = lib_name("fulcrum_task_garbage");
    std::fs::write(
        dir.join(&name),
        "this is not a shared object, just text".repeat(4),
    )
    .unwrap();
    let d = dir.display().to_string();
    let (code, text) = fulcrum_in(&dir, &[], &["plugins", "--path", &d]);
    assert_eq!(code, 0, "{text}");
    let line = text
        .lines()
        .find(|l| l.contains(&name))
        .unwrap_or_else(|| panic!("{name} not reported:\n{text}"));
    assert!(line.starts_with("skipped:"), "{line}");
    assert!(line.contains("not a loadable library"), "{line}");
    // dlerror's own words (glibc: "invalid ELF header").
    #[cfg(target_os = "linux")]
    assert!(line.contains("invalid ELF header"), "{line}");
    // The search path is printed whole: the folders whose code is trusted.
    assert!(text.contains("folders whose code you trust"), "{text}");
    assert!(text.contains(&format!("  {d}")), "{text}");
}

#[test]
fn an_unknown_frame_is_refused_at_the_scenes_key_before_the_plugin_is_created() {
    let dir = temp_dir("unknown_frame");
    let scene = format!(
        "{SCENE}[[task]]\nplugin = \"virtual_fixture\"\nparameters = {{ shape = \"plane\", frame = \"slu.tool\" }}\n"
    );
    let path = dir.join("frames.toml");
    std::fs::write(&path, &scene).unwrap();
    let (code, text) = fulcrum_in(&dir, &[], &["check", &path.display().to_string()]);
    assert_eq!(code, 2, "{text}");
    let line = scene
        .lines()
        .position(|l| l.contains("slu.tool"))
        .expect("line")
        + 1;
    let col = scene
        .lines()
        .nth(line - 1)
        .unwrap()
        .find("\"slu.tool\"")
        .unwrap()
        + 1;
    assert!(
        text.contains(&format!("frames.toml:{line}:{col}")),
        "no frames.toml:{line}:{col} in:\n{text}"
    );
    assert!(text.contains("no frame `slu.tool` in the chain"), "{text}");
    assert!(
        text.contains("one of: world, lars.base, lars.stage, lars.rcm, lars.tool"),
        "the frames are not listed:\n{text}"
    );
}

/// Every `pub enum` / `pub struct` of the shared vocabulary is defined once in framework/:
/// in fulcrum-types.
#[test]
fn the_plugin_vocabulary_is_defined_once() {
    let mut files = Vec::new();
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    walk(&repo_root().join("framework"), &mut files);
    assert!(files.len() > 20, "framework/ sources not found");
    for ty in [
        "Motion",
        "Coord",
        "Space",
        "CommandMode",
        "BackendShape",
        "TaskShape",
        "PluginKind",
        "ParamType",
        "Dimension",
    ] {
        let mut defs = Vec::new();
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for l in text.lines() {
                let t = l.trim_start();
                if t.starts_with(&format!("pub enum {ty} "))
                    || t.starts_with(&format!("pub struct {ty} "))
                    || t.starts_with(&format!("pub struct {ty}("))
                    || t.starts_with(&format!("{ty}, \""))
                {
                    defs.push(f.strip_prefix(repo_root()).unwrap().display().to_string());
                }
            }
        }
        assert_eq!(defs.len(), 1, "`{ty}` is defined in {defs:?}");
        assert!(
            defs[0].starts_with("framework/types/"),
            "`{ty}` is defined in {defs:?}"
        );
    }
}

/// The search path's order (docs/plugin-abi.md, README "Plugins"): the scene's
/// `plugin_path`, then `$FULCRUM_PLUGIN_PATH` in its order, then the folder of the `fulcrum`
/// executable; a plugin found in an earlier folder is the one used. Copies of `rigid_tool`
/// in a scene folder `a` and in `b` and `c` (on the variable as `b:c`) are taken away one by
/// one: `check` names the file it loaded, each time from the first folder that still holds
/// one; `lars`, only beside the executable, is found there throughout. `fulcrum plugins
/// --path a` prints the folders in the same order.
#[test]
fn the_search_path_is_the_scenes_folders_then_the_variables_then_the_executables() {
    let dir = temp_dir("search_order");
    let file = lib_name("fulcrum_robot_rigid_tool");
    let folders: Vec<PathBuf> = ["a", "b", "c"].iter().map(|f| dir.join(f)).collect();
    for f in &folders {
        std::fs::create_dir_all(f).unwrap();
        copy(&build_dir().join(&file), &f.join(&file));
    }
    std::fs::write(
        dir.join("scene.toml"),
        format!("[scene]\nplugin_path = [\"a\"]\n{SCENE}"),
    )
    .unwrap();
    let var = PathBuf::from(format!("{}:{}", folders[1].display(), folders[2].display()));
    let env = [("FULCRUM_PLUGIN_PATH", var.as_path())];
    // The file `check` names for a robot, made absolute (a scene folder's path is printed
    // relative to the scene, whose folder is the current one here).
    let loaded = |text: &str, robot: &str| -> PathBuf {
        let line = text
            .lines()
            .find(|l| l.contains(&format!("plugin `{robot}` (")))
            .unwrap_or_else(|| panic!("no {robot} in:\n{text}"));
        let p = PathBuf::from(line.rsplit_once('(').unwrap().1.trim_end_matches(')'));
        std::fs::canonicalize(dir.join(&p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    };
    let exe_dir = std::fs::canonicalize(build_dir()).unwrap();
    for (k, expected) in folders
        .iter()
        .map(|f| f.join(&file))
        .chain([exe_dir.join(&file)])
        .enumerate()
    {
        let (code, text) = fulcrum_in(&dir, &env, &["check", "scene.toml"]);
        assert_eq!(code, 0, "{text}");
        let got = loaded(&text, "rigid_tool");
        assert_eq!(
            got,
            std::fs::canonicalize(&expected).unwrap(),
            "with copies in {:?}, rigid_tool came from {}",
            &folders[k.min(3)..],
            got.display()
        );
        let lars = loaded(&text, "lars");
        assert_eq!(lars, exe_dir.join(lib_name("fulcrum_robot_lars")));
        if k < 3 {
            std::fs::remove_file(folders[k].join(&file)).unwrap();
        }
    }
    // The order as `plugins` prints it: --path first, then the variable's, then the
    // executable's folder.
    let a = folders[0].display().to_string();
    let (code, text) = fulcrum_in(&dir, &env, &["plugins", "--path", &a]);
    assert_eq!(code, 0, "{text}");
    let listed: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("search path"))
        .skip(1)
        .map(|l| l.trim().to_string())
        .collect();
    let want: Vec<String> = folders
        .iter()
        .map(|f| f.display().to_string())
        .chain([build_dir().display().to_string()])
        .collect();
    assert_eq!(listed, want, "{text}");
}
