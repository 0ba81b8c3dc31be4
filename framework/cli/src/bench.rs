//! `fulcrum bench SCENE`: the optimizer tick of a scene, split into kinematics (robots'
//! FK and Jacobians, chain composition, tick buffers), assembly (task updates through the
//! plugin ABI, QP assembly, the row check) and solve, for every solver that can take the
//! scene, over a kinematic simulation of the scene (as `fulcrum run` does without a
//! backend). Median and p99 in µs, so that a user can size loop rates. Build with
//! `--release` for meaningful numbers.

use crate::outln;
use std::path::Path;
use std::time::Instant;

use fulcrum_host::assemble::build;
use fulcrum_host::{Registry, Scene};
use nalgebra::DVector;
use serde_json::{json, Map, Value};

fn stats(v: &mut [f64]) -> Value {
    v.sort_by(f64::total_cmp);
    json!({ "median": percentile(v, 0.5), "p99": percentile(v, 0.99) })
}

/// Runs the command.
pub fn cmd_bench(path: &Path, ticks: u64, json_out: bool) -> Result<(), String> {
    let probe = Scene::load(path).map_err(|e| e.to_string())?;
    let mut out = Map::new();
    for &solver in solvers_for(&probe)? {
        out.insert(solver.to_string(), bench_solver(&probe, solver, ticks)?);
    }
    let name = probe.name.clone();
    let report = json!({
        "scene": name,
        "build": if cfg!(debug_assertions) { "debug" } else { "release" },
        "solvers": out,
    });
    if json_out {
        outln!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    print_table(&name, &report);
    Ok(())
}

/// The solvers that can take the scene: the dense one only without cones.
fn solvers_for(probe: &Scene) -> Result<&'static [&'static str], String> {
    let has_cones = {
        let mut reg = Registry::new();
        let b = build(probe, &mut reg).map_err(|e| e.to_string())?;
        b.controller.level_qps().iter().any(|q| q.has_cones())
    };
    Ok(if has_cones {
        &["clarabel"]
    } else {
        &["dense", "clarabel"]
    })
}

/// The scene's ticks with `solver`, over a kinematic simulation: the count of steady ticks,
/// of failed solves, and the statistics of each part of the tick.
fn bench_solver(probe: &Scene, solver: &str, ticks: u64) -> Result<Value, String> {
    let mut scene = probe.clone();
    scene.optimizer.solver.0 = solver.to_string();
    let mut reg = Registry::new();
    let mut b = build(&scene, &mut reg).map_err(|e| e.to_string())?;
    let dt = b.optimizer.dt;
    let n_ticks = ticks.min(((b.optimizer.duration / dt).round() as u64).max(1));
    let mut q = b.start.clone();
    b.controller.start(&q).map_err(|e| e.to_string())?;
    let mut sdot = DVector::zeros(q.len());
    let (mut kin, mut asm, mut sol, mut tot) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut failed = 0u64;
    for k in 0..n_ticks {
        let t0 = Instant::now();
        let o = b
            .controller
            .tick(&q, k as f64 * dt, k, &mut sdot)
            .map_err(|e| format!("tick {k}: {e}"))?;
        let total = t0.elapsed().as_secs_f64() * 1e6;
        if o.status != fulcrum_core::SolveStatus::Solved {
            failed += 1;
        }
        for (qi, v) in q.iter_mut().zip(sdot.iter()) {
            *qi += v * dt;
        }
        // The first ticks set solvers up (and warm their caches): not steady state.
        if k >= 10.min(n_ticks / 2) {
            kin.push(o.kinematics_us);
            asm.push(o.assembly_us);
            sol.push(o.solve_us);
            tot.push(total);
        }
    }
    Ok(json!({
        "ticks": tot.len(),
        "failed_solves": failed,
        "tick_us": stats(&mut tot),
        "kinematics_us": stats(&mut kin),
        "assembly_us": stats(&mut asm),
        "solve_us": stats(&mut sol),
    }))
}

/// The report as a table: a line per solver, median / p99 of each part.
fn print_table(name: &str, report: &Value) {
    outln!(
        "scene {name}: optimizer tick, µs ({} build; median / p99)",
        report["build"].as_str().unwrap_or("")
    );
    outln!(
        "  {:<9} {:>17} {:>17} {:>17} {:>17}",
        "solver",
        "kinematics",
        "assembly",
        "solve",
        "tick"
    );
    for (s, v) in report["solvers"].as_object().into_iter().flatten() {
        let cell = |k: &str| {
            format!(
                "{:>8.2} / {:>6.2}",
                v[k]["median"].as_f64().unwrap_or(0.0),
                v[k]["p99"].as_f64().unwrap_or(0.0)
            )
        };
        outln!(
            "  {:<9} {:>17} {:>17} {:>17} {:>17}",
            s,
            cell("kinematics_us"),
            cell("assembly_us"),
            cell("solve_us"),
            cell("tick_us")
        );
    }
}

/// The value at fraction `p` of a sorted sample (nearest rank; 0 for none).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}
