//! Whether the build the tests run is the build of this tree: the tests run the `fulcrum`
//! binary and load the plugin libraries of `target/<profile>`, which `cargo test` and
//! `cargo nextest` build only as far as the test crate needs (not the binary, not the
//! plugins). After an edit without `cargo build --workspace`, a scene test would judge the
//! old code and pass or fail for it (it happened: a polish change looked green locally and
//! failed on a clean clone). Each artifact's dep-info file (`NAME.d`, written by cargo next
//! to it) lists the sources it was built from; one newer than the artifact means stale.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// The sources listed in dep-info `text` (`OUTPUT: SRC SRC …`, spaces in names escaped
/// as `\ `).
pub fn dep_info_sources(text: &str) -> Vec<PathBuf> {
    let Some((_, rest)) = text.split_once(": ") else {
        return Vec::new();
    };
    let line = rest.lines().next().unwrap_or("");
    line.replace("\\ ", "\u{0}")
        .split_whitespace()
        .map(|s| PathBuf::from(s.replace('\u{0}', " ")))
        .collect()
}

/// The first source of `artifact` (per its dep-info file `dep_info`) modified after it,
/// with its time; `None` if none is, or either file is missing (no dep-info: not a cargo
/// artifact; a source gone: the artifact of a crate since removed, which nothing loads).
pub fn newer_source(artifact: &Path, dep_info: &Path) -> Option<(PathBuf, SystemTime)> {
    let built = std::fs::metadata(artifact)
        .and_then(|m| m.modified())
        .ok()?;
    let text = std::fs::read_to_string(dep_info).ok()?;
    dep_info_sources(&text).into_iter().find_map(|src| {
        let t = std::fs::metadata(&src).and_then(|m| m.modified()).ok()?;
        (t > built).then_some((src, t))
    })
}

/// Panics, naming the file, if `fulcrum` or a plugin library in `dir` is older than one of
/// its sources.
pub fn assert_fresh(dir: &Path) {
    let mut artifacts = vec![dir.join(format!("fulcrum{}", std::env::consts::EXE_SUFFIX))];
    if let Ok(rd) = std::fs::read_dir(dir) {
        artifacts.extend(rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| {
            p.extension()
                .is_some_and(|x| x == std::env::consts::DLL_EXTENSION)
        }));
    }
    for artifact in artifacts {
        // `libfoo.so` ↔ `libfoo.d`, `fulcrum` ↔ `fulcrum.d`.
        let dep_info = artifact.with_extension("d");
        if let Some((src, _)) = newer_source(&artifact, &dep_info) {
            panic!(
                "{} is older than its source {} (edited after the last build): run \
                 `cargo build --workspace` first; the tests run this build's binary and \
                 plugins, which `cargo test` and `cargo nextest` do not rebuild",
                artifact.display(),
                src.display()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn dep_info_lists_its_sources_with_escaped_spaces() {
        let text = "/t/debug/fulcrum: /w/a.rs /w/my\\ dir/b.rs\n\n/w/a.rs:\n";
        assert_eq!(
            dep_info_sources(text),
            vec![PathBuf::from("/w/a.rs"), PathBuf::from("/w/my dir/b.rs")]
        );
    }

    #[test]
    fn an_artifact_older_than_a_source_is_stale_and_a_newer_one_is_not() {
        let dir = crate::temp_dir("fresh");
        let (art, d, src) = (dir.join("tool"), dir.join("tool.d"), dir.join("src.rs"));
        std::fs::write(&src, "fn main() {}").unwrap();
        std::fs::write(&art, "binary").unwrap();
        std::fs::write(&d, format!("{}: {}\n", art.display(), src.display())).unwrap();
        let t0 = SystemTime::now();
        let set = |p: &Path, t: SystemTime| {
            std::fs::File::options()
                .write(true)
                .open(p)
                .unwrap()
                .set_modified(t)
                .unwrap()
        };
        set(&src, t0);
        set(&art, t0 + Duration::from_secs(5));
        let fresh = newer_source(&art, &d);
        set(&src, t0 + Duration::from_secs(10));
        let stale = newer_source(&art, &d);
        assert_eq!(fresh, None, "built after its source");
        assert_eq!(
            stale.map(|(p, _)| p),
            Some(src),
            "its source edited after the build"
        );
    }
}
