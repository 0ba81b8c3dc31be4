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

fn saved(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// The QPs the bench saved whose finding is fixed (`tests/corpus/differential/*.json`)
/// must stay fixed: the dense solver solves each, certified, in agreement with clarabel
/// or shown right by the certificate.
#[test]
fn the_fixed_findings_stay_fixed() {
    let dir = repo_root().join("tests/corpus/differential");
    let files = saved(&dir);
    let tol = Tolerances::default();
    let mut problems = Vec::new();
    for f in &files {
        match differential::recheck(f, &tol) {
            Ok(lines) => lines.iter().for_each(|l| println!("ok: {l}")),
            Err(bad) => problems.extend(bad),
        }
    }
    println!("{} fixed findings re-checked", files.len());
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The findings still open (`tests/corpus/differential/open/*.json`, each described in
/// docs/dense-qp.md, "Open findings"): each must still reproduce. When one stops
/// reproducing (fixed), this test fails until its file moves up to the fixed ones, so the
/// list of open findings is never stale.
#[test]
fn the_open_findings_still_reproduce_and_are_listed() {
    let dir = repo_root().join("tests/corpus/differential/open");
    let files = saved(&dir);
    assert!(
        !files.is_empty() || !dir.exists(),
        "{} exists but holds no QP file",
        dir.display()
    );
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
