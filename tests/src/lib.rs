//! Helpers shared by Fulcrum's integration tests: where the workspace build put the
//! plugins and the `fulcrum` binary, scenes written to temporary files, a small
//! deterministic PRNG, and finite-difference Jacobians; and the differential test harness
//! of the per-tick QPs ([`qpgen`] generates them from the scenes, [`kkt`] certifies
//! answers, [`differential`] runs both solvers and compares, [`hierarchy`] the random
//! hierarchies against a lexicographic reference).

pub mod differential;
pub mod fresh;
pub mod hierarchy;
pub mod kkt;
pub mod python;
pub mod qpgen;
pub mod realtime;

use std::path::{Path, PathBuf};

use fulcrum_core::Chain;
use fulcrum_host::{assemble, Assembled, Registry, Scene};

/// The build folder holding the plugin libraries and `fulcrum` (`target/<profile>`):
/// the parent of the `deps` (tests) or `examples` (the differential bench) folder the
/// executable runs from.
///
/// Checked once per process to be the build of this tree ([`fresh::assert_fresh`]).
pub fn build_dir() -> PathBuf {
    static CHECKED: std::sync::Once = std::sync::Once::new();
    let dir = profile_dir();
    CHECKED.call_once(|| fresh::assert_fresh(&dir));
    dir
}

fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let deps = exe.parent().expect("exe folder");
    let dir = if deps
        .file_name()
        .is_some_and(|n| n == "deps" || n == "examples")
    {
        deps.parent().expect("profile folder")
    } else {
        deps
    };
    dir.to_path_buf()
}

/// The `fulcrum` binary of this build.
pub fn fulcrum_bin() -> PathBuf {
    build_dir().join(format!("fulcrum{}", std::env::consts::EXE_SUFFIX))
}

/// Runs `fulcrum ARGS…` from the repository root and returns its exit code (−1 when killed
/// by a signal), stdout and stderr.
pub fn run_fulcrum<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> (i32, String, String) {
    let out = std::process::Command::new(fulcrum_bin())
        .args(args)
        .current_dir(repo_root())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `fulcrum run SCENE --out OUT EXTRA…`, asserts that it succeeded (printing its
/// stdout and stderr otherwise), and returns the text of the run's summary.json.
pub fn run_scene(scene: &Path, out: &Path, extra: &[&str]) -> String {
    run_scene_printing(scene, out, extra).0
}

/// As [`run_scene`], and the run's stdout too.
pub fn run_scene_printing(scene: &Path, out: &Path, extra: &[&str]) -> (String, String) {
    run_scene_exiting(scene, out, extra, 0)
}

/// As [`run_scene_printing`] for a run that must exit with `code` (3 for a FAULT: README,
/// "Exit codes").
pub fn run_scene_exiting(scene: &Path, out: &Path, extra: &[&str], code: i32) -> (String, String) {
    let o = std::process::Command::new(fulcrum_bin())
        .arg("run")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        o.status.code(),
        Some(code),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    (summary, stdout)
}

/// A scene's text with `lines` added at the top of its `[optimizer]` table (which must
/// exist: a scene without one would silently keep its defaults).
pub fn with_optimizer_lines(text: &str, lines: &str) -> String {
    assert!(
        text.contains("[optimizer]\n"),
        "the scene has no [optimizer] table"
    );
    text.replacen("[optimizer]\n", &format!("[optimizer]\n{lines}\n"), 1)
}

/// The SVD of `m` for the references and certificates, which must not rest on a
/// decomposition whose rotations did not settle: it stops with the matrix.
pub fn settled_svd(m: &nalgebra::DMatrix<f64>) -> fulcrum_core::svd::Svd {
    let svd = fulcrum_core::svd::Svd::new(m);
    assert!(
        svd.converged,
        "the reference's SVD did not settle on this {}×{} matrix: {m}",
        m.nrows(),
        m.ncols()
    );
    svd
}

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repo root")
        .to_path_buf()
}

/// A fresh, empty temporary folder for one test, removed when the test passes and kept
/// (its path printed) when it fails. Each test runs on a thread of its own under libtest:
/// the folders a thread made are removed when it exits, unless a panic on that thread
/// (a failed assertion) marked it failed first.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fulcrum-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    cleanup::register(&d);
    d
}

/// The removal of [`temp_dir`]'s folders at the end of a test.
mod cleanup {
    use std::cell::RefCell;
    use std::path::{Path, PathBuf};
    use std::sync::Once;

    /// The folders of this thread's test, and whether it failed.
    struct Folders {
        paths: Vec<PathBuf>,
        failed: bool,
    }

    impl Drop for Folders {
        fn drop(&mut self) {
            for p in &self.paths {
                if self.failed {
                    eprintln!("kept the failed test's folder {}", p.display());
                } else {
                    let _ = std::fs::remove_dir_all(p);
                }
            }
        }
    }

    thread_local! {
        static FOLDERS: RefCell<Folders> = const {
            RefCell::new(Folders { paths: Vec::new(), failed: false })
        };
    }

    /// Marks the panicking thread's test failed, then reports the panic as before. A
    /// panic inside a plugin (a fixture that panics on purpose, caught by its trampoline
    /// and reported as an error) is not the test failing.
    fn install_hook() {
        static HOOK: Once = Once::new();
        HOOK.call_once(|| {
            let previous = std::panic::take_hook();
            std::panic::set_hook(Box::new(move |info| {
                let in_plugin = info.location().is_some_and(|l| {
                    let f = l.file();
                    ["fixtures/", "plugins/", "robots/"]
                        .iter()
                        .any(|p| f.contains(p))
                });
                if !in_plugin {
                    let _ = FOLDERS.try_with(|f| {
                        if let Ok(mut f) = f.try_borrow_mut() {
                            f.failed = true;
                        }
                    });
                }
                previous(info);
            }));
        });
    }

    pub(super) fn register(path: &Path) {
        install_hook();
        FOLDERS.with(|f| f.borrow_mut().paths.push(path.to_path_buf()));
    }
}

/// Writes `text` as a scene file and returns its path.
pub fn write_scene(dir: &Path, file: &str, text: &str) -> PathBuf {
    let p = dir.join(file);
    std::fs::write(&p, text).expect("write scene");
    p
}

/// Parses and assembles a scene from text, finding plugins in this build.
pub fn assemble_text(name: &str, text: &str) -> Result<Assembled, String> {
    let dir = temp_dir(name);
    let path = write_scene(&dir, &format!("{name}.toml"), text);
    assemble_file(&path)
}

/// Parses and assembles a scene file, finding plugins in this build.
pub fn assemble_file(path: &Path) -> Result<Assembled, String> {
    let mut scene = Scene::load(path).map_err(|e| e.to_string())?;
    scene.plugin_path.push(build_dir());
    let mut reg = Registry::new();
    assemble(&scene, &mut reg).map_err(|e| e.to_string())
}

/// xorshift64*: deterministic, good enough to spread test states.
pub struct Rng(u64);

impl Rng {
    /// Seeded generator (seed ≠ 0).
    pub fn new(seed: u64) -> Self {
        Rng(seed.max(1))
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Central-difference world-frame Jacobian of frame `frame` of `chain` at `q` with step
/// `h`: linear rows from the frame origin's positions, angular rows from the skew part of
/// `(R(q+h) − R(q−h)) R(q)ᵀ / 2h`. Columns as the chain's state.
pub fn fd_jacobian(chain: &mut Chain, q: &[f64], frame: usize, h: f64) -> Vec<[f64; 6]> {
    chain.evaluate(q).expect("evaluate");
    let r0 = *chain.pose(frame).rotation.matrix();
    let mut cols = Vec::new();
    for c in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[c] += h;
        qm[c] -= h;
        chain.evaluate(&qp).expect("evaluate");
        let pp = *chain.pose(frame);
        chain.evaluate(&qm).expect("evaluate");
        let pm = *chain.pose(frame);
        let v = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
        let dr = (pp.rotation.matrix() - pm.rotation.matrix()) / (2.0 * h) * r0.transpose();
        let w = [
            0.5 * (dr[(2, 1)] - dr[(1, 2)]),
            0.5 * (dr[(0, 2)] - dr[(2, 0)]),
            0.5 * (dr[(1, 0)] - dr[(0, 1)]),
        ];
        cols.push([v.x, v.y, v.z, w[0], w[1], w[2]]);
    }
    chain.evaluate(q).expect("evaluate");
    cols
}

/// Central-difference actuator Jacobian (n_act × dof, as columns).
pub fn fd_actuator_jacobian(chain: &mut Chain, q: &[f64], h: f64) -> Vec<Vec<f64>> {
    let mut cols = Vec::new();
    for c in 0..q.len() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[c] += h;
        qm[c] -= h;
        chain.evaluate(&qp).expect("evaluate");
        let ap: Vec<f64> = chain.actuator_values().iter().copied().collect();
        chain.evaluate(&qm).expect("evaluate");
        let am: Vec<f64> = chain.actuator_values().iter().copied().collect();
        cols.push(
            ap.iter()
                .zip(&am)
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect(),
        );
    }
    chain.evaluate(q).expect("evaluate");
    cols
}

/// Builds the fixture plugins (their own workspace, `tests/fixtures`) into
/// `target/fixtures` once per test process and returns the folder holding the libraries.
pub fn fixture_dir() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let target = build_dir().parent().expect("target").join("fixtures");
        cargo_build(&repo_root().join("tests/fixtures/Cargo.toml"), &target);
        target.join("debug")
    })
    .clone()
}

/// The one target folder of every crate the tests build outside the workspace (the
/// template, the guide's example, `fulcrum new` crates): they share their dependencies'
/// builds (the plugin API and its code generators), so each is compiled once per run.
pub fn out_of_tree_target() -> PathBuf {
    build_dir().parent().expect("target").join("out-of-tree")
}

/// `cargo build` of a manifest into a target folder, panicking with cargo's output on
/// failure.
pub fn cargo_build(manifest: &Path, target: &Path) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["build", "--quiet", "--manifest-path"])
        .arg(manifest)
        .arg("--target-dir")
        .arg(target)
        .output()
        .expect("run cargo");
    assert!(
        out.status.success(),
        "cargo build of {} failed:\n{}",
        manifest.display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// File name of a library called `stem` on this platform (`libstem.so` on Linux).
pub fn lib_name(stem: &str) -> String {
    format!(
        "{}{stem}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    )
}

/// Parses a scene from text and builds its controller, finding plugins in this build.
pub fn build_text(name: &str, text: &str) -> Result<fulcrum_host::assemble::Built, String> {
    let dir = temp_dir(name);
    let path = write_scene(&dir, &format!("{name}.toml"), text);
    let mut scene = Scene::load(&path).map_err(|e| e.to_string())?;
    scene.plugin_path.push(build_dir());
    let mut reg = Registry::new();
    fulcrum_host::assemble::build(&scene, &mut reg).map_err(|e| e.to_string())
}

/// Column `name` of a CSV with a header line (trajectory.csv), parsed as numbers.
pub fn csv_column(csv: &str, name: &str) -> Vec<f64> {
    let header: Vec<&str> = csv.lines().next().expect("a header").split(',').collect();
    let c = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

/// Column `name` of a CSV with a header line, as text (trajectory.csv's `status`).
pub fn csv_text_column(csv: &str, name: &str) -> Vec<String> {
    let header: Vec<&str> = csv.lines().next().expect("a header").split(',').collect();
    let c = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').nth(c).unwrap().to_string())
        .collect()
}

/// Waits until `path` holds at least `bytes` bytes (a run under way has written that
/// much), failing after `limit`.
pub fn wait_for_bytes(path: &Path, bytes: u64, limit: std::time::Duration) {
    let t0 = std::time::Instant::now();
    while std::fs::metadata(path).map_or(0, |m| m.len()) < bytes {
        assert!(
            t0.elapsed() < limit,
            "{} has not reached {bytes} bytes in {limit:?}",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}
