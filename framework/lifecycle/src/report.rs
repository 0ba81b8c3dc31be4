//! The run's report for a terminal, as lines: the caller prints them (the CLI and the Zenoh
//! bridge on stdout, Python keeps them), so the words are the same from every front end.

use fulcrum_core::Motion;
use fulcrum_report::RunInfo;
use fulcrum_runtime::RunReport;
use serde_json::Value;

/// The report of a run for its terminal, line by line, from the summary.
pub fn report_lines(
    info: &RunInfo,
    report: &RunReport,
    summary: &Value,
    out: &std::path::Path,
    plot_files: &[&str],
) -> Vec<String> {
    let mut lines = vec![header_line(info, report)];
    lines.extend(figure_lines(summary));
    joint_lines(&mut lines, info, summary);
    loop_lines(&mut lines, info, report);
    input_lines(&mut lines, report);
    change_lines(&mut lines, report, summary);
    lines.extend(failure_lines(summary));
    ending_lines(&mut lines, report, summary, out, plot_files);
    lines
}

/// The scene, its clock, ticks, rows and solvers.
fn header_line(info: &RunInfo, report: &RunReport) -> String {
    let backend = if info.backend.from_scene {
        format!(", backend {}", info.backend.plugin)
    } else {
        String::new()
    };
    format!(
        "scene {} ({}{backend}): {} ticks of {} s, {} rows per tick, solver {}",
        info.scene,
        if info.realtime {
            "real time"
        } else {
            "lockstep"
        },
        report.optimizer_ticks,
        info.dt,
        info.rows_per_tick,
        info.solvers.join(" / ")
    )
}

/// Each joint's excursion in the scene's units, then the solve times and statuses.
fn joint_lines(lines: &mut Vec<String>, info: &RunInfo, summary: &Value) {
    for (j, m) in &info.joints {
        let ex = summary["joint_excursion"][j].as_f64().unwrap_or(f64::NAN);
        let shown = match m {
            Motion::Linear => format!("{:.6} mm", ex * 1e3),
            Motion::Angular => format!("{:.6} deg", ex.to_degrees()),
        };
        lines.push(format!("  {j:<10} moved {shown}"));
    }
    lines.push(format!(
        "  solve time: median {:.1} us, p99 {:.1} us; statuses: {}",
        summary["solve_time_us"]["median"].as_f64().unwrap_or(0.0),
        summary["solve_time_us"]["p99"].as_f64().unwrap_or(0.0),
        summary["status_counts"]
    ));
}

/// The loops' periods and lateness (over a real backend: the ideal one has no clock).
fn loop_lines(lines: &mut Vec<String>, info: &RunInfo, report: &RunReport) {
    if !info.backend.ideal {
        for s in &report.stats {
            let (p50, p99, max) = s.lateness();
            lines.push(format!(
                "  {:<9} period {:.3} ms, {} cycles, lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us, {} overruns",
                s.name,
                s.period * 1e3,
                s.cycles,
                p50 * 1e6,
                p99 * 1e6,
                max * 1e6,
                s.overruns
            ));
        }
    }
}

/// The operator input's counts.
fn input_lines(lines: &mut Vec<String>, report: &RunReport) {
    if let Some((name, c)) = &report.input {
        lines.push(format!(
            "  input {name}: {} commands, {} refused; ticks active {}, clutched {}, released {}, silent {}, refused {}",
            c.commands,
            c.refused,
            c.active_ticks,
            c.clutched_ticks,
            c.released_ticks,
            c.silent_ticks,
            c.refused_ticks
        ));
    }
}

/// The live parameter changes, the first ten with their outcome.
fn change_lines(lines: &mut Vec<String>, report: &RunReport, summary: &Value) {
    if report.changes_applied + report.changes_refused > 0 {
        lines.push(format!(
            "  parameter changes: {} applied, {} refused",
            report.changes_applied, report.changes_refused
        ));
        for c in summary["changes"]["first"]
            .as_array()
            .into_iter()
            .flatten()
            .take(10)
        {
            lines.push(format!(
                "    tick {} (t = {} s): {}.{} = {}: {} {}",
                c["tick"],
                c["t"],
                c["task"].as_str().unwrap_or("?"),
                c["parameter"].as_str().unwrap_or("?"),
                c["value"].as_str().unwrap_or("?"),
                if c["applied"] == true {
                    "applied,"
                } else {
                    "REFUSED:"
                },
                c["result"].as_str().unwrap_or("")
            ));
        }
    }
}

/// A FAULT, dropped telemetry, where the outputs are, and how a run that did not complete
/// ended.
fn ending_lines(
    lines: &mut Vec<String>,
    report: &RunReport,
    summary: &Value,
    out: &std::path::Path,
    plot_files: &[&str],
) {
    if let Some(x) = &report.fault {
        lines.push(format!("  FAULT at t = {} s: {}", x.t, x.message));
    }
    if report.dropped > 0 {
        lines.push(format!("  telemetry dropped: {}", report.dropped));
    }
    let ended = summary["ended"].as_str().unwrap_or("?");
    if ended == "io_error" {
        lines.push(format!(
            "  outputs in {}: cut short by the I/O error (on stderr: what was not written, and \
             what is on disk)",
            out.display()
        ));
    } else {
        lines.push(format!(
            "  wrote {} (run.mcap, trajectory.csv, timing.csv, summary.json{})",
            out.display(),
            plot_files
                .iter()
                .filter_map(|f| f.strip_suffix(".png"))
                .map(|f| format!(", {f}.png/svg"))
                .collect::<String>()
        ));
    }
    if ended != "completed" {
        lines.push(format!(
            "  ended: {ended} after {} of {} ticks, at t = {} s{}",
            report.ticks_run,
            report.optimizer_ticks,
            report.end_t,
            match &summary["ended_reason"] {
                Value::String(r) => format!(" ({r})"),
                _ => String::new(),
            }
        ));
    }
}

/// What a run's summary (or a log's report) says its scene's tasks measured: the suture
/// figures, about the suture task's frame, in a scene with a suture task (the drift of its
/// centre from its start point, its rotation about its start z axis); every task output's
/// smallest and largest value over the run.
pub fn figure_lines(summary: &Value) -> Vec<String> {
    let mut lines = Vec::new();
    let f = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    if let Some(s) = summary["suture"].as_object() {
        let task = s.get("task").and_then(Value::as_str).unwrap_or("?");
        let frame = s.get("frame").and_then(Value::as_str).unwrap_or("?");
        let measured = summary["max_drift_m_source"]
            .as_str()
            .is_some_and(|s| s.starts_with("encoder"));
        if measured {
            lines.push(format!(
                "  suture `{task}` (frame {frame}): centre drift from encoders + FK {:.3e} m ({:.3} µm); commanded {:.3e} m",
                f("max_drift_m"),
                f("max_drift_m") * 1e6,
                f("commanded_max_drift_m")
            ));
        } else {
            lines.push(format!(
                "  suture `{task}` (frame {frame}): max drift of its centre {:.3e} m ({:.3e} mm)",
                f("max_drift_m"),
                f("max_drift_m") * 1e3
            ));
        }
        lines.push(format!(
            "  suture `{task}`: rotation about its start z axis {:.9} deg",
            f("rotation_deg")
        ));
    }
    if let Some(outputs) = summary["task_outputs"]
        .as_object()
        .filter(|o| !o.is_empty())
    {
        lines.push("  task outputs over the run (min .. max, SI):".to_string());
        let width = outputs.keys().map(String::len).max().unwrap_or(0);
        let num = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.4e}"));
        for (name, v) in outputs {
            lines.push(format!(
                "    {name:<width$}  {} .. {}",
                num(&v["min"]),
                num(&v["max"])
            ));
        }
    }
    lines
}

/// What went wrong in a run, from its summary: fallbacks and lower levels that failed (each
/// a finding even when every tick ended solved) and the first failed tick.
pub fn failure_lines(summary: &Value) -> Vec<String> {
    let mut lines = Vec::new();
    let fb = &summary["fallback"];
    let pf = fb["primary_failures"].as_u64().unwrap_or(0);
    if pf > 0 {
        let first = &fb["first_primary_failure"];
        lines.push(format!(
            "  FALLBACK: the primary solver ({}) failed on {pf} ticks; the fallback solved {} of them; first at tick {} (t = {} s): {}",
            fb["primary"].as_str().unwrap_or("?"),
            fb["fallback_successes"].as_u64().unwrap_or(0),
            first["tick"],
            first["t"],
            first["primary"].as_str().unwrap_or("")
        ));
    }
    let lower = &summary["lower_level_failures"];
    let lt = lower["ticks"].as_u64().unwrap_or(0);
    if lt > 0 {
        let first = &lower["first"];
        lines.push(format!(
            "  LOWER LEVEL FAILED on {lt} ticks, each sent the answer of the level above it \
             (every constraint met, the levels above at their optima); first at tick {} \
             (t = {} s), level {}: {}",
            first["tick"],
            first["t"],
            first["level"],
            first["detail"].as_str().unwrap_or("")
        ));
    }
    let f = &summary["first_failure"];
    if f.is_object() {
        lines.push(format!(
            "  first failed solve: tick {} (t = {} s): {} ({}) (joint rates held at zero on failed ticks)",
            f["tick"],
            f["t"],
            f["status"].as_str().unwrap_or(""),
            f["detail"].as_str().unwrap_or("")
        ));
        if let Some(c) = f["conflicting_tasks"].as_array().filter(|c| !c.is_empty()) {
            let names: Vec<&str> = c.iter().filter_map(Value::as_str).collect();
            lines.push(format!("  conflicting tasks: {}", names.join(", ")));
        }
    }
    lines
}
