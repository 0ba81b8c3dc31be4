//! The differential bench of the per-tick QPs: generates QPs from every scene of `tasks/`
//! (`fulcrum_tests::qpgen`), solves each with the dense solver (warm and cold) and clarabel,
//! certifies every answer (`fulcrum_tests::kkt`), prints a summary (QPs per scene and case,
//! disagreements, worst differences, failures of each solver, time) and every finding, and
//! saves each QP with a finding as a QP file under `tests/corpus/differential/` (one file
//! per QP, named by scene, case, seed, scenario index, tick and level), which the CI test
//! `tests/tests/differential.rs` then re-checks.
//!
//! ```sh
//! cargo build --release --workspace      # the plugins, loaded from target/release
//! cargo run --release -p fulcrum-tests --example differential -- --instances 100000
//! cargo run --release -p fulcrum-tests --example differential -- --seed 7 --replay 1234
//! cargo run --release -p fulcrum-tests --example differential -- --instances 0 --hierarchies 10000
//! ```
//!
//! Options: `--instances N` (QPs, default 100000), `--seed S` (default 1), `--first I`
//! (first scenario index, default 0), `--out DIR` (default `tests/corpus/differential`),
//! `--no-save`, `--replay I` (print scenario I of the seed, its scene text, states and
//! every QP's answers, and stop), `--hierarchies N` (the hierarchy family,
//! `fulcrum_tests::hierarchy`: N random hierarchies through the controller with both
//! solvers against the lexicographic reference; default 10000, 0 for none).

use std::path::PathBuf;
use std::time::Instant;

use fulcrum_tests::differential::{self, Summary};
use fulcrum_tests::kkt::Tolerances;
use fulcrum_tests::qpgen::Generator;
use fulcrum_tests::{build_dir, repo_root};

const USAGE: &str =
    "differential [--instances N] [--seed S] [--first I] [--out DIR] [--no-save] [--replay I]
  --instances N  QPs to generate and solve (default 100000)
  --seed S       the run's seed (default 1)
  --first I      first scenario index (default 0)
  --out DIR      where QPs with findings are saved (default tests/corpus/differential)
  --no-save      save nothing
  --replay I     print scenario I of the seed in full and stop
  --hierarchies N  random hierarchies against the lexicographic reference (default 10000)
  --first-hierarchy F  the hierarchies' first seed (default 1; with FULCRUM_HIERARCHY_SEED=F
                 and --hierarchies 1, one hierarchy printed in full)";

struct Args {
    instances: usize,
    seed: u64,
    first: u64,
    out: PathBuf,
    save: bool,
    replay: Option<u64>,
    hierarchies: u64,
    first_hierarchy: u64,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        instances: 100_000,
        seed: 1,
        first: 0,
        out: repo_root().join("tests/corpus/differential"),
        save: true,
        replay: None,
        hierarchies: 10_000,
        first_hierarchy: 1,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().ok_or_else(|| format!("{k} needs a value"));
        let num = |s: String| {
            s.replace('_', "")
                .parse::<u64>()
                .map_err(|e| format!("{s}: {e}"))
        };
        match k.as_str() {
            "--instances" => a.instances = num(val()?)? as usize,
            "--seed" => a.seed = num(val()?)?,
            "--first" => a.first = num(val()?)?,
            "--out" => a.out = PathBuf::from(val()?),
            "--no-save" => a.save = false,
            "--replay" => a.replay = Some(num(val()?)?),
            "--hierarchies" => a.hierarchies = num(val()?)?,
            "--first-hierarchy" => a.first_hierarchy = num(val()?)?,
            "--help" | "-h" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}` (see --help)")),
        }
    }
    Ok(a)
}

fn replay(
    generator: &mut Generator,
    seed: u64,
    index: u64,
    tol: &Tolerances,
) -> Result<(), String> {
    let sc = generator.scenario(seed, index)?;
    println!(
        "scene {} case {} seed {seed} index {index}: {} levels\n--- scene text ---\n{}\n---",
        sc.scene,
        sc.case.name(),
        sc.levels,
        sc.text
    );
    println!("q0 = {:?}", sc.q0);
    for t in &sc.ticks {
        println!(
            "tick {}: q = {:?}; controller: {} {}",
            t.tick,
            t.q,
            t.status.name(),
            t.detail
        );
    }
    for r in differential::solve_scenario(&sc, tol) {
        println!(
            "tick {} level {} (m = {}, held pairs {}, x unique: {}):",
            r.tick,
            r.level,
            r.qp.m(),
            r.qp.held_pairs,
            r.unique
        );
        for (name, a) in [
            ("dense warm", &r.warm),
            ("dense cold", &r.cold),
            ("clarabel", &r.clarabel),
        ] {
            match (&a.x, &a.cert) {
                (Some(x), Some(c)) => println!(
                    "  {name}: {} primal {:.2e} stationarity {:.2e} objective {:.9e} active {:?}\n    x = {:?}",
                    a.detail,
                    c.primal,
                    c.stationarity,
                    c.objective,
                    c.multipliers,
                    x.as_slice()
                ),
                _ => println!("  {name}: {}: {}", a.status.name(), a.detail),
            }
        }
        for f in r.findings() {
            println!("  FINDING {}", differential::describe(&r, &f));
        }
    }
    Ok(())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    if args.instances == 0 && args.replay.is_none() {
        hierarchies(args.first_hierarchy, args.hierarchies);
        return;
    }
    let mut generator = match Generator::new(&build_dir()) {
        Ok(g) => g,
        Err(e) => {
            eprintln!(
                "error: {e}\n(the plugins are loaded from {}: run `cargo build --release --workspace` first)",
                build_dir().display()
            );
            std::process::exit(1);
        }
    };
    let tol = Tolerances::default();
    if let Some(i) = args.replay {
        if let Err(e) = replay(&mut generator, args.seed, i, &tol) {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
        return;
    }
    let t0 = Instant::now();
    let mut summary = Summary::default();
    let mut saved = Vec::new();
    let mut lines = Vec::new();
    let mut index = args.first;
    let mut next_progress = 10_000;
    while summary.qps < args.instances {
        // In chunks, so that progress can be shown.
        differential::run(
            &mut generator,
            args.seed,
            index..index + 100,
            &tol,
            &mut summary,
            |r, fs| {
                for f in fs {
                    let line = differential::describe(r, f);
                    eprintln!("FINDING {line}");
                    lines.push(line);
                }
                if args.save {
                    match differential::save(&args.out, r, fs) {
                        Ok(p) => saved.push(p),
                        Err(e) => eprintln!("error: saving: {e}"),
                    }
                }
            },
        );
        index += 100;
        if summary.qps >= next_progress {
            eprintln!(
                "... {} QPs, {} scenarios, {} findings, {:.0} s",
                summary.qps,
                summary.scenarios,
                lines.len(),
                t0.elapsed().as_secs_f64()
            );
            next_progress += 10_000;
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    println!("seed {}, scenarios {}..{}", args.seed, args.first, index);
    print!("{}", summary.report());
    println!("time: {secs:.1} s ({:.2} ms per QP, all three solves, generation and certificates included)", secs * 1e3 / summary.qps.max(1) as f64);
    println!("findings: {}", lines.len());
    for l in &lines {
        println!("  {l}");
    }
    if args.save {
        println!("saved {} QP files:", saved.len());
        for p in &saved {
            println!("  {}", p.display());
        }
    }
    hierarchies(args.first_hierarchy, args.hierarchies);
}

/// The hierarchy family: `count` random hierarchies, seeds from `first`, against the
/// lexicographic reference.
fn hierarchies(first: u64, count: u64) {
    if count == 0 {
        return;
    }
    let t0 = Instant::now();
    let last = first + count - 1;
    let tally = fulcrum_tests::hierarchy::run(first..=last);
    println!("hierarchy family (seeds {first}..={last}):");
    print!("{}", tally.report());
    println!("time: {:.1} s", t0.elapsed().as_secs_f64());
}
