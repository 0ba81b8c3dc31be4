//! The differential test of the per-tick QPs (issue 9, item 2): QPs generated from every
//! scene of `tasks/` by the framework itself (`fulcrum_tests::qpgen`: joints at and past
//! their limits, tightened and pinned limits, fixtures on their boundary, drifted suture
//! centres, one to three priority levels), each solved by the dense solver (warm along its
//! scenario and cold) and by clarabel, each answer judged by an independent KKT certificate
//! (`fulcrum_tests::kkt`). The seeds are fixed; a failure prints the scene, case, seed and
//! scenario index, which `Generator::scenario(seed, index)` replays
//! (`cargo run --release -p fulcrum-tests --example differential -- --seed S --replay I`).
//!
//! The other two re-solve the QPs saved by the bench: the fixed findings
//! (`tests/corpus/differential/`) must stay fixed, the open ones (`.../open/`, listed in
//! docs/dense-qp.md) must still reproduce until they are fixed and moved.

use fulcrum_tests::differential::{self, Summary};
use fulcrum_tests::kkt::Tolerances;
use fulcrum_tests::qpgen::Generator;
use fulcrum_tests::{build_dir, repo_root};

/// Seeds of the CI run, and scenarios per seed (≈ 2.3 QPs each: 1-3 ticks of 1-3 levels; 3 × 160 gives ≈ 1100).
const SEEDS: [u64; 3] = [20_260_101, 9, 424_242];
const SCENARIOS_PER_SEED: u64 = 160;
/// The brief's floor on the QPs per run.
const MIN_QPS: usize = 1000;

#[test]
fn dense_and_clarabel_agree_on_generated_qps_and_the_dense_answers_are_certified() {
    let mut generator = Generator::new(&build_dir())
        .unwrap_or_else(|e| panic!("{e} (run `cargo build --workspace` first: the plugins)"));
    let tol = Tolerances::default();
    let mut summary = Summary::default();
    let mut findings = Vec::new();
    let t0 = std::time::Instant::now();
    for seed in SEEDS {
        differential::run(
            &mut generator,
            seed,
            0..SCENARIOS_PER_SEED,
            &tol,
            &mut summary,
            |r, fs| {
                for f in fs {
                    findings.push(differential::describe(r, f));
                }
            },
        );
    }
    println!("{}", summary.report());
    println!("time: {:.1} s", t0.elapsed().as_secs_f64());
    for f in &findings {
        println!("FINDING {f}");
    }
    assert!(
        summary.generation_errors.is_empty(),
        "the generator failed: {:#?}",
        summary.generation_errors
    );
    assert!(
        summary.qps >= MIN_QPS,
        "only {} QPs generated, want ≥ {MIN_QPS}",
        summary.qps
    );
    assert!(
        findings.is_empty(),
        "{} findings (disagreements > {:e}, dense failures on feasible QPs, uncertified dense answers); replay with the seed and index:\n{}",
        findings.len(),
        differential::DISAGREEMENT,
        findings.join("\n")
    );
    // The other disagreements (both certified, clarabel uncertified, ...) are counted in the
    // report above, not refused: docs/dense-qp.md, "The differential harness".
    assert_eq!(summary.disagreements_against_dense(), 0);
}

/// The QP files of a findings folder, sorted; none when the folder does not exist.
fn saved(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| {
                e.unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
                    .path()
            })
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => panic!("{}: {e}", dir.display()),
    };
    files.sort();
    files
}

/// A file's name without `.json`.
fn stem(p: &std::path::Path) -> String {
    p.file_stem().unwrap().to_string_lossy().into_owned()
}

/// The section of docs/dense-qp.md headed `### Open findings`, up to the next heading.
fn open_findings_section() -> String {
    let doc = std::fs::read_to_string(repo_root().join("docs/dense-qp.md")).unwrap();
    let start = doc
        .find("### Open findings")
        .expect("docs/dense-qp.md has no `### Open findings` section");
    let rest = &doc[start + 3..];
    let end = rest.find("\n#").map_or(rest.len(), |i| i + 1);
    rest[..end].to_string()
}

/// The names in the first backticks of each paragraph of `section` that starts with
/// `**{label}`: `**Resolved (DATE): `NAME`**` or `**Open (DATE): `NAME`**`.
fn named_findings(section: &str, label: &str) -> Vec<String> {
    let mut names: Vec<String> = section
        .lines()
        .filter(|l| l.starts_with(&format!("**{label}")))
        .filter_map(|l| l.split('`').nth(1))
        .filter(|n| !n.contains('/'))
        .map(str::to_string)
        .collect();
    names.sort();
    names
}

/// The QPs the bench saved whose finding is fixed (`tests/corpus/differential/*.json`)
/// must stay fixed: the dense solver solves each instance of each file, alone and warm
/// along the file (a finding of a warm start keeps the instances before it), certified, in
/// agreement with clarabel or shown right by the certificate. Every finding docs/dense-qp.md
/// lists as resolved "now with the fixed ones" must be there, and no file may be empty:
/// an empty folder or file used to pass.
#[test]
fn the_fixed_findings_stay_fixed() {
    let dir = repo_root().join("tests/corpus/differential");
    let files = saved(&dir);
    let names: Vec<String> = files.iter().map(|f| stem(f)).collect();
    let documented = named_findings(&open_findings_section(), "Resolved");
    assert!(
        !documented.is_empty(),
        "docs/dense-qp.md names no resolved finding kept as a QP file"
    );
    for d in &documented {
        assert!(
            names.contains(d),
            "docs/dense-qp.md says `{d}` is kept with the fixed findings, but {} has no {d}.json",
            dir.display()
        );
    }
    let tol = Tolerances::default();
    let mut problems = Vec::new();
    let mut instances = 0;
    for f in &files {
        let (_, insts) = fulcrum_core::qpfile::read(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(!insts.is_empty(), "{}: no instance", f.display());
        match differential::recheck(f, &tol) {
            Ok(lines) => {
                // One verdict per instance: none was left unjudged.
                assert_eq!(lines.len(), insts.len(), "{}", f.display());
                lines.iter().for_each(|l| println!("ok: {l}"));
            }
            Err(bad) => problems.extend(bad),
        }
        instances += insts.len();
    }
    println!(
        "{} fixed findings re-checked ({instances} QPs)",
        files.len()
    );
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The findings still open (`tests/corpus/differential/open/*.json`) are exactly those
/// docs/dense-qp.md lists under "Open findings" (`**Open (DATE): `NAME`**`; none today: the
/// section says "None is open"), and each still reproduces. When one stops reproducing
/// (fixed), this test fails until its file moves up to the fixed ones, so the list of open
/// findings is never stale; a file added without its description, or a description
/// without its file, fails too (the folder's absence used to pass whatever the docs said).
#[test]
fn the_open_findings_still_reproduce_and_are_listed() {
    let dir = repo_root().join("tests/corpus/differential/open");
    let files = saved(&dir);
    let section = open_findings_section();
    let listed = named_findings(&section, "Open");
    let names: Vec<String> = files.iter().map(|f| stem(f)).collect();
    assert_eq!(
        names,
        listed,
        "the QP files in {} and the open findings docs/dense-qp.md lists differ",
        dir.display()
    );
    if listed.is_empty() {
        assert!(
            section.contains("**None is open**"),
            "no open finding is listed or kept, and docs/dense-qp.md does not say `**None is open**`"
        );
    } else {
        assert!(
            !section.contains("**None is open**"),
            "docs/dense-qp.md says `**None is open**` and lists {listed:?}"
        );
    }
    let tol = Tolerances::default();
    let mut fixed = Vec::new();
    for f in &files {
        match differential::recheck(f, &tol) {
            Ok(_) => fixed.push(f.display().to_string()),
            Err(bad) => bad.iter().for_each(|b| println!("KNOWN OPEN: {b}")),
        }
    }
    println!("{} open findings re-checked", files.len());
    assert!(
        fixed.is_empty(),
        "these open findings no longer reproduce: move them to tests/corpus/differential/ and update docs/dense-qp.md:\n{}",
        fixed.join("\n")
    );
}
