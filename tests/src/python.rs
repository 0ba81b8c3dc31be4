//! The Python the tests run: a virtual environment of their own (`target/python-venv`),
//! made on first use with the pinned packages of `tests/python/requirements.txt`, so that
//! the README's test command is all the set-up anyone does (it used to need a `pip install`
//! nobody was told about). Made once per build folder, under a file lock (the tests run
//! side by side: threads of one binary, or processes of their own under cargo-nextest);
//! reused while the requirements are unchanged.
//!
//! `FULCRUM_TEST_PYTHON` names a Python that already has the packages instead (no venv is
//! made). When the venv cannot be made (no python3, no `venv` module, no access to PyPI),
//! every test that needs it fails with the same message, naming what is missing.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use crate::{build_dir, repo_root};

/// The interpreter of the tests' venv (made if needed), or why there is none.
pub fn try_python() -> Result<PathBuf, String> {
    static PY: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    PY.get_or_init(|| match std::env::var_os("FULCRUM_TEST_PYTHON") {
        Some(p) => Ok(PathBuf::from(p)),
        None => venv(&build_dir().join("..").join("python-venv")),
    })
    .clone()
}

/// The interpreter of the tests' venv; fails the calling test with the reason there is
/// none.
pub fn python() -> PathBuf {
    try_python().unwrap_or_else(|e| panic!("{e}"))
}

fn requirements() -> PathBuf {
    repo_root().join("tests/python/requirements.txt")
}

/// Makes (or finds) the venv at `dir` with the requirements installed. It is made in a
/// sibling folder and renamed into place once its packages are in, so that a run cut short
/// (a killed test, a full disk) leaves no half-made venv that later runs would trust.
fn venv(dir: &Path) -> Result<PathBuf, String> {
    let py = dir.join("bin/python3");
    let req = std::fs::read_to_string(requirements())
        .map_err(|e| format!("{}: {e}", requirements().display()))?;
    let stamp = |d: &Path| d.join("requirements.installed");
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    let lock_path = dir.with_extension("lock");
    let lock =
        std::fs::File::create(&lock_path).map_err(|e| format!("{}: {e}", lock_path.display()))?;
    // SAFETY: flock on the descriptor of `lock`, open for the call and held to the end.
    unsafe {
        use std::os::unix::io::AsRawFd;
        libc::flock(lock.as_raw_fd(), libc::LOCK_EX);
    }
    if py.exists() && std::fs::read_to_string(stamp(dir)).is_ok_and(|s| s == req) {
        return Ok(py);
    }
    let fail = |what: &str, out: Option<std::process::Output>| {
        let tail = out.map(|o| {
            let t = String::from_utf8_lossy(&o.stderr).into_owned()
                + &String::from_utf8_lossy(&o.stdout);
            t.lines()
                .rev()
                .take(12)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join("\n")
        });
        format!(
            "the tests' Python tools ({}) could not be installed into {}: {what}{}\n\
             The tests need python3 (3.8 or newer) with its `venv` module (Debian: \
             python3-venv) and access to PyPI, once; or set FULCRUM_TEST_PYTHON to a Python \
             that has those packages.",
            requirements().display(),
            dir.display(),
            tail.map(|t| format!(":\n{t}")).unwrap_or_default()
        )
    };
    let partial = dir.with_extension("partial");
    let _ = std::fs::remove_dir_all(&partial);
    let o = Command::new("python3")
        .args(["-m", "venv"])
        .arg(&partial)
        .output()
        .map_err(|e| fail(&format!("python3 cannot be run ({e})"), None))?;
    if !o.status.success() {
        return Err(fail("`python3 -m venv` failed", Some(o)));
    }
    let o = Command::new(partial.join("bin/python3"))
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            // Byte-compiling every module of Ray and SciPy at install was 34 s of the 78 s
            // an install took (44 s without); Python compiles what a test imports, once.
            "--no-compile",
            "-r",
        ])
        .arg(requirements())
        .output()
        .map_err(|e| fail(&format!("{} cannot be run ({e})", partial.display()), None))?;
    if !o.status.success() {
        return Err(fail("`pip install` failed", Some(o)));
    }
    std::fs::write(stamp(&partial), req).map_err(|e| format!("{}: {e}", partial.display()))?;
    // Scripts in bin/ keep the partial path in their #! line; the tests only ever run
    // `python3 -m ...`, which finds its venv from where the interpreter is.
    let _ = std::fs::remove_dir_all(dir);
    std::fs::rename(&partial, dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(py)
}
