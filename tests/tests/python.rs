//! The `fulcrum` Python package (python/, issue 22): its pytest suite (python/tests) run
//! against the native module of this build (target/PROFILE/lib_fulcrum.so, staged as
//! `fulcrum/_fulcrum.abi3.so` beside the package's Python sources) in the tests' own venv,
//! so the README's test command runs it. pytest's exit code and output decide.

use std::path::{Path, PathBuf};
use std::process::Command;

use fulcrum_tests::python::python;
use fulcrum_tests::{build_dir, fixture_dir, fulcrum_bin, lib_name, repo_root, temp_dir};

/// The package staged for import: its Python files and this build's native module.
fn staged_package(dir: &Path) -> PathBuf {
    let pkg = dir.join("fulcrum");
    std::fs::create_dir_all(&pkg).unwrap();
    let src = repo_root().join("python/fulcrum");
    for entry in std::fs::read_dir(&src).unwrap().flatten() {
        let p = entry.path();
        if p.extension().is_some_and(|x| x == "py") {
            std::fs::copy(&p, pkg.join(p.file_name().unwrap())).unwrap();
        }
    }
    let native = build_dir().join(format!(
        "{}_fulcrum{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    assert!(
        native.is_file(),
        "{} is missing: the README's test command builds it (`cargo build --workspace`)",
        native.display()
    );
    std::fs::copy(&native, pkg.join("_fulcrum.abi3.so")).unwrap();
    dir.to_path_buf()
}

#[test]
fn the_python_package_passes_its_pytest_suite() {
    let dir = temp_dir("python");
    let path = staged_package(&dir.join("site"));
    let work = dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let out = Command::new(python())
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        // pytest's tmp_path folders inside this test's own (removed with it), not under
        // the temp directory's pytest-of-USER, which pytest keeps three runs of.
        .arg("--basetemp")
        .arg(dir.join("pytest"))
        .arg(repo_root().join("python/tests"))
        .env("PYTHONPATH", &path)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .env("FULCRUM_REPO", repo_root())
        .env("FULCRUM_BIN", fulcrum_bin())
        .env("FULCRUM_TEST_WORK", &work)
        .env(
            "FULCRUM_PANICKY",
            fixture_dir().join(lib_name("fixture_panicky")),
        )
        .current_dir(&work)
        .output()
        .expect("pytest");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{text}");
    assert!(out.status.success(), "pytest failed:\n{text}");
    assert!(text.contains(" passed"), "pytest ran no test:\n{text}");
}
