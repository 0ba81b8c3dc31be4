//! `fulcrum qp FILE`: re-solves every instance of a QP file in sequence with one solver
//! (warm along the sequence where the solver can be; a new solver object only when the
//! problem's shape changes), and reports answers, statuses and solve times, with the
//! error against `x_ref` (or the file's own `x`) when there is one.

use crate::outln;
use std::path::Path;
use std::time::Instant;

use fulcrum_core::qpfile::{self, relative_error};
use fulcrum_core::{Qp, SolveStatus, Solver};
use nalgebra::DVector;
use serde_json::json;

/// What decides whether a solver object can be reused: n, m, cones, finite bounds.
type ShapeKey = (usize, usize, Vec<usize>, Vec<bool>);

fn shape(qp: &Qp) -> ShapeKey {
    let finite: Vec<bool> = qp
        .lb
        .iter()
        .chain(qp.ub.iter())
        .map(|v| v.is_finite())
        .collect();
    (qp.n(), qp.m(), qp.cone_dims.clone(), finite)
}

fn make(name: &str, qp: &Qp) -> Result<Box<dyn Solver>, String> {
    fulcrum_host::solvers::make_solver(name, qp).map_err(|e| e.to_string())
}

/// Runs the command.
pub fn cmd_qp(file: &Path, solver: &str, json_out: bool) -> Result<(), String> {
    let (_meta, instances) = qpfile::read(file).map_err(|e| e.to_string())?;
    if instances.is_empty() {
        return Err(format!("{}: no instances", file.display()));
    }
    let mut current: Option<(ShapeKey, Box<dyn Solver>)> = None;
    let mut results = Vec::new();
    let mut worst = 0.0f64;
    let mut times = Vec::new();
    let mut statuses = std::collections::BTreeMap::new();
    for inst in &instances {
        let key = shape(&inst.qp);
        if current.as_ref().is_none_or(|(k, _)| *k != key) {
            current = Some((key, make(solver, &inst.qp)?));
        }
        let s = &mut current.as_mut().expect("set above").1;
        let mut x = DVector::zeros(inst.qp.n());
        let t0 = Instant::now();
        let info = s.solve(&inst.qp, &mut x);
        let us = t0.elapsed().as_secs_f64() * 1e6;
        times.push(us);
        *statuses.entry(info.status.name()).or_insert(0usize) += 1;
        let x: Vec<f64> = x.iter().copied().collect();
        let reference = inst.x_ref.as_ref().or(inst.x.as_ref());
        let err = reference
            .filter(|_| info.status == SolveStatus::Solved)
            .map(|r| relative_error(&x, r));
        if let Some(e) = err {
            worst = worst.max(e);
        }
        results.push(json!({
            "x": x,
            "status": info.status.name(),
            "detail": info.detail,
            "solve_us": us,
            "rel_error": err,
        }));
    }
    let name = current
        .as_ref()
        .map_or(solver.to_string(), |(_, s)| s.name().to_string());
    if json_out {
        let out = json!({ "solver": name, "instances": results });
        outln!(
            "{}",
            serde_json::to_string(&out).map_err(|e| e.to_string())?
        );
        return Ok(());
    }
    times.sort_by(f64::total_cmp);
    outln!(
        "{}: {} instances solved with {name}",
        file.display(),
        instances.len()
    );
    outln!("  statuses: {statuses:?}");
    outln!(
        "  solve time: median {:.1} us, max {:.1} us (solve call only, warm along the sequence)",
        times[times.len() / 2],
        times[times.len() - 1]
    );
    outln!("  worst relative error vs x_ref (or x): {worst:.3e}");
    Ok(())
}
