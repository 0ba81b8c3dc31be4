//! The documents a newcomer reads stay true to the repository (issue 21): README.md and
//! docs/ cite only files a clone has (no `shared/` of the developers' machine, no path
//! that does not exist), and docs/architecture.md names every crate of the workspace.

use fulcrum_tests::repo_root;

/// README.md and every docs/*.md, with their text.
fn documents() -> Vec<(String, String)> {
    let root = repo_root();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    files.extend(docs);
    files
        .into_iter()
        .map(|p| {
            let name = p.strip_prefix(&root).unwrap().display().to_string();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}

/// The repository paths a text names: words starting with a top-level folder of the
/// repository (`docs/…`, `tasks/…`, `framework/…`, ...), cut at the first character a path
/// does not have.
fn paths_named(text: &str) -> Vec<String> {
    const TOP: [&str; 7] = [
        "docs/",
        "tasks/",
        "framework/",
        "plugins/",
        "robots/",
        "tests/",
        ".ci/",
    ];
    let mut out = Vec::new();
    for (i, _) in text.char_indices() {
        let rest = &text[i..];
        let before = text[..i].chars().last();
        if before
            .is_some_and(|c| c.is_alphanumeric() || c == '/' || c == '.' || c == '_' || c == '-')
        {
            continue;
        }
        if let Some(top) = TOP.iter().find(|t| rest.starts_with(*t)) {
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || "/._-".contains(c)))
                .unwrap_or(rest.len());
            let p = rest[..end].trim_end_matches(['.', '/']);
            // A bare folder name followed by a word (`tests/ integration`) is prose.
            if p.len() > top.len() && !p.contains('*') {
                out.push(p.to_string());
            }
        }
    }
    out
}

#[test]
fn the_docs_cite_no_file_a_clone_lacks() {
    let root = repo_root();
    let mut bad = Vec::new();
    let mut checked = 0;
    for (doc, text) in documents() {
        for (n, line) in text.lines().enumerate() {
            // `../shared` without a slash too (a command's argument, `script ../shared 5`).
            if line.contains("shared/") || line.contains("../shared") {
                bad.push(format!(
                    "{doc}:{}: cites `shared/`, which a clone does not have",
                    n + 1
                ));
            }
            for p in paths_named(line) {
                checked += 1;
                if !root.join(&p).exists() {
                    bad.push(format!("{doc}:{}: `{p}` does not exist", n + 1));
                }
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} paths found: the scan is broken"
    );
    assert!(
        bad.is_empty(),
        "{} dangling references:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

/// Every source, script, scene and doc of the repository (by extension, and the CI's and
/// the tests' scripts), with its path from the root: not `target/`, hidden folders but
/// `.ci/`, or what a test run leaves in the tree (`__pycache__`).
fn repository_texts(
    dir: &std::path::Path,
    root: &std::path::Path,
    out: &mut Vec<(String, String)>,
) {
    const KINDS: [&str; 11] = [
        "rs", "md", "py", "toml", "sh", "c", "h", "txt", "json", "urdf", "yml",
    ];
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().to_string();
        if p.is_dir() {
            let skip = name == "target" || name == "__pycache__" || name.starts_with('.');
            if !skip || name == ".ci" {
                repository_texts(&p, root, out);
            }
            continue;
        }
        let script = name == "run" && (dir == root.join(".ci") || dir == root.join("tests"));
        let kind = p.extension().is_some_and(|x| KINDS.iter().any(|k| x == *k));
        if kind || script {
            if let Ok(text) = std::fs::read_to_string(&p) {
                out.push((p.strip_prefix(root).unwrap().display().to_string(), text));
            }
        }
    }
}

/// No file of the repository names a path of the machine it was written on (the project's
/// own checkout, the maintainers' `shared/` folder beside it): a clone has neither. (Two
/// source comments and a benchmark table did, and the docs test above reads docs only.)
#[test]
fn no_file_names_a_path_of_the_maintainers_machine() {
    let root = repo_root();
    let mut texts = Vec::new();
    repository_texts(&root, &root, &mut texts);
    assert!(texts.len() > 200, "only {} files read", texts.len());
    let this = "tests/tests/docs.rs";
    let mut bad = Vec::new();
    for (file, text) in texts.iter().filter(|(f, _)| f != this) {
        for (n, line) in text.lines().enumerate() {
            for needle in [
                "/work/main",
                "/work/shared",
                "../shared",
                "shared/qp-corpus",
            ] {
                if line.contains(needle) {
                    bad.push(format!("{file}:{}: `{needle}`", n + 1));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Every row of docs/reliability.md is held by a test that exists: its last cell names at
/// least one test function of the repository, and every name there that reads as a test
/// function (three underscores or more; `name…` for a prefix) is one (`fn` in Rust, `def`
/// in Python). A renamed or deleted test leaves its promise unheld, and this says which.
#[test]
fn every_reliability_row_names_tests_that_exist() {
    let root = repo_root();
    let doc = std::fs::read_to_string(root.join("docs/reliability.md")).unwrap();
    let mut texts = Vec::new();
    repository_texts(&root, &root, &mut texts);
    let code: String = texts
        .iter()
        .filter(|(f, _)| f.ends_with(".rs") || f.ends_with(".py"))
        .map(|(_, t)| t.as_str())
        .collect();
    let defined = |name: &str| {
        let prefix = name.strip_suffix('…');
        let base = prefix.unwrap_or(name);
        ["fn ", "def "].iter().any(|kw| {
            code.match_indices(&format!("{kw}{base}")).any(|(i, m)| {
                let next = code[i + m.len()..].chars().next();
                prefix.is_some() || !next.is_some_and(|c| c.is_alphanumeric() || c == '_')
            })
        })
    };
    let mut rows = 0;
    let mut bad = Vec::new();
    for line in doc.lines().filter(|l| {
        l.starts_with("| ") && l[2..].chars().next().is_some_and(|c| c.is_ascii_digit())
    }) {
        rows += 1;
        let row = line.split('|').nth(1).unwrap_or("").trim().to_string();
        let held = line
            .trim_end()
            .trim_end_matches('|')
            .rsplit('|')
            .next()
            .unwrap_or("");
        let names: Vec<&str> = held
            .split('`')
            .skip(1)
            .step_by(2)
            .filter(|n| {
                n.matches('_').count() >= 3
                    && n.chars().all(|c| {
                        c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '…'
                    })
            })
            .collect();
        if names.is_empty() {
            bad.push(format!("row {row}: names no test"));
        }
        for n in names {
            if !defined(n) {
                bad.push(format!("row {row}: `{n}` is no test function"));
            }
        }
    }
    assert!(rows >= 36, "only {rows} rows read");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn the_architecture_names_every_workspace_crate() {
    let root = repo_root();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let doc = std::fs::read_to_string(root.join("docs/architecture.md")).unwrap();
    let value: toml::Value = toml::from_str(&manifest).unwrap();
    let members = value["workspace"]["members"].as_array().unwrap();
    assert!(members.len() > 20);
    let missing: Vec<&str> = members
        .iter()
        .map(|m| m.as_str().unwrap())
        .filter(|m| !doc.contains(m) && !m.starts_with("plugins/") && !m.starts_with("robots/"))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/architecture.md does not name: {missing:?}"
    );
    // Plugins and robots are named as a family (`robots/*, plugins/*`).
    assert!(doc.contains("robots/*") && doc.contains("plugins/*"));
}

/// Every `.rs` file under `dir`, recursively.
fn rust_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// A crate whose manifest turns its test harness off (`test = false`: no unit-test binary
/// to build; `doctest = false`: no rustdoc run, which CI time asked for) has none to run:
/// no `#[test]` or `#[cfg(test)]` in its src/, and no code fence in its doc comments. A
/// test added there later fails here instead of never running.
#[test]
fn a_crate_without_its_test_harness_has_no_test_it_would_skip() {
    let root = repo_root();
    let manifest = std::fs::read_to_string(root.join("Cargo.toml")).unwrap();
    let value: toml::Value = toml::from_str(&manifest).unwrap();
    let mut off = 0;
    for m in value["workspace"]["members"].as_array().unwrap() {
        let dir = root.join(m.as_str().unwrap());
        let crate_manifest: toml::Value =
            toml::from_str(&std::fs::read_to_string(dir.join("Cargo.toml")).unwrap()).unwrap();
        let lib = crate_manifest.get("lib");
        let flag = |key: &str| {
            lib.and_then(|l| l.get(key))
                .and_then(|v| v.as_bool())
                .is_some_and(|v| !v)
        };
        let (no_tests, no_doctests) = (flag("test"), flag("doctest"));
        off += usize::from(no_tests) + usize::from(no_doctests);
        for f in rust_files(&dir.join("src")) {
            let text = std::fs::read_to_string(&f).unwrap();
            if no_tests {
                assert!(
                    !text.contains("#[test]") && !text.contains("#[cfg(test)]"),
                    "{}: unit tests, but {}/Cargo.toml says `test = false`",
                    f.display(),
                    m.as_str().unwrap()
                );
            }
            if no_doctests {
                let fence = text.lines().find(|l| {
                    let t = l.trim_start();
                    (t.starts_with("///") || t.starts_with("//!")) && t.contains("```")
                });
                assert!(
                    fence.is_none(),
                    "{}: a doc-comment code block ({}), but {}/Cargo.toml says `doctest = false`",
                    f.display(),
                    fence.unwrap_or_default().trim(),
                    m.as_str().unwrap()
                );
            }
        }
    }
    assert!(
        off > 20,
        "only {off} harnesses off: the check checks little"
    );
}

/// Issue 22 item 1: every front end depends on the run's lifecycle and none on another:
/// the CLI, the Zenoh bridge and the Python module each name `fulcrum-lifecycle` among
/// their dependencies and none of the other two.
#[test]
fn the_front_ends_depend_on_the_lifecycle_and_not_on_each_other() {
    let root = repo_root();
    let fronts = [
        ("framework/cli", "fulcrum-cli"),
        ("framework/zenoh", "fulcrum-zenoh"),
        ("framework/python", "fulcrum-python"),
    ];
    for (dir, _) in fronts {
        let text = std::fs::read_to_string(root.join(dir).join("Cargo.toml")).unwrap();
        let manifest: toml::Value = toml::from_str(&text).unwrap();
        let deps = manifest["dependencies"].as_table().unwrap();
        assert!(
            deps.contains_key("fulcrum-lifecycle"),
            "{dir} does not use the lifecycle"
        );
        for (_, other) in fronts {
            assert!(!deps.contains_key(other), "{dir} depends on {other}");
        }
    }
}
