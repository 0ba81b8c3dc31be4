//! The report of a run re-made from its log alone (run.mcap; `fulcrum report
//! RUN_DIR_OR_MCAP`), so that a log from a real robot, or a run killed before its stop, is
//! studied with the same tools. Reads every complete record (a killed run's log too) and
//! writes `report.json` and the plots into the output folder (default: the log's folder).

use std::path::{Path, PathBuf};

use fulcrum_core::Motion;
use fulcrum_runtime::Decimated;
use serde_json::{json, Map, Value};

use crate::{write_plots, PLOT_POINTS};

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// Re-makes the report; returns report.json's path and its content.
pub fn report(
    input: &Path,
    out: Option<&Path>,
    no_plots: bool,
) -> Result<(PathBuf, Value), String> {
    let file = if input.is_dir() {
        input.join(fulcrum_log::FILE_NAME)
    } else {
        input.to_path_buf()
    };
    let log = fulcrum_log::read(&file)?;
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => file
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    };
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    let names: Vec<String> = log
        .metadata
        .get("joints")
        .map(|j| j.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    let motions: Vec<Motion> = log
        .metadata
        .get("joint_units")
        .map(|u| {
            u.split(',')
                .map(|x| {
                    if x == "m" {
                        Motion::Linear
                    } else {
                        Motion::Angular
                    }
                })
                .collect()
        })
        .unwrap_or_else(|| vec![Motion::Angular; names.len()]);
    let n = names.len();
    let mut lo = vec![f64::INFINITY; n];
    let mut hi = vec![f64::NEG_INFINITY; n];
    let mut series = Decimated::new(n + 3, PLOT_POINTS);
    let (mut max_cmd, mut max_meas, mut measured) = (0.0f64, 0.0f64, false);
    let mut statuses: Map<String, Value> = Map::new();
    let mut ticks = 0u64;
    let mut last_t = 0.0f64;
    let mut state = Value::Null;
    let mut faults = Vec::new();
    let with_backend = log.metadata.get("measured").is_some_and(|m| m == "true");
    // A tick's messages arrive in order: joints, gripper, outputs, then /solver, which
    // closes the tick (the commanded drift counts on solved ticks only, as in the summary).
    let mut q: Vec<f64> = Vec::new();
    let mut t_tick = 0.0;
    let (mut cmd_drift, mut meas_drift) = (0.0f64, 0.0f64);
    let (mut cmd_vec, mut meas_vec) = (Vec::new(), Vec::new());
    let mut row = Vec::with_capacity(n + 3);
    for m in &log.messages {
        let v = &m.value;
        match m.topic.as_str() {
            "/joints/commanded" => {
                q = floats(&v["position"]);
                t_tick = m.t;
            }
            "/gripper/commanded" => {
                cmd_drift = v["drift_norm"].as_f64().unwrap_or(f64::NAN);
                cmd_vec = floats(&v["drift"]);
            }
            "/gripper/measured" => {
                measured = true;
                meas_drift = v["drift_norm"].as_f64().unwrap_or(f64::NAN);
                meas_vec = floats(&v["drift"]);
            }
            "/solver" => {
                last_t = m.t;
                let s = v["status"].as_str().unwrap_or("?").to_string();
                // The kinematic run's last row is the final state, not a solve.
                let solve = s != "final";
                ticks += u64::from(solve);
                if s == "solved" || !with_backend {
                    max_cmd = max_cmd.max(cmd_drift);
                }
                max_meas = max_meas.max(meas_drift);
                for (j, x) in q.iter().enumerate().take(n) {
                    lo[j] = lo[j].min(*x);
                    hi[j] = hi[j].max(*x);
                }
                row.clear();
                row.extend_from_slice(&q);
                row.extend(if with_backend { &meas_vec } else { &cmd_vec });
                row.resize(n + 3, f64::NAN);
                series.push(t_tick, &row);
                if solve {
                    let c = statuses.get(&s).and_then(Value::as_u64).unwrap_or(0) + 1;
                    statuses.insert(s, json!(c));
                }
            }
            "/operating_state" => state = v.clone(),
            "/faults" => faults.push(v.clone()),
            _ => {}
        }
    }
    let excursion: Map<String, Value> = names
        .iter()
        .enumerate()
        .map(|(j, name)| {
            (
                name.clone(),
                json!(if lo[j].is_finite() {
                    hi[j] - lo[j]
                } else {
                    0.0
                }),
            )
        })
        .collect();
    let report = json!({
        "log": file.display().to_string(),
        "scene": log.metadata.get("scene"),
        "complete": !log.truncated,
        "ticks": ticks,
        "last_t": last_t,
        "max_drift_m": if measured { max_meas } else { max_cmd },
        "max_drift_m_source": if measured { "encoder readings and forward kinematics (/gripper/measured)" } else { "commanded joints (/gripper/commanded)" },
        "commanded_max_drift_m": max_cmd,
        "joint_excursion": excursion,
        "status_counts": statuses,
        "operating_state": state,
        "faults": faults,
        "units": "SI: m, rad, s",
    });
    let path = dir.join("report.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&report).unwrap_or_default(),
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if !no_plots && !series.t.is_empty() {
        let joints: Vec<(String, Motion)> =
            names.iter().cloned().zip(motions.iter().copied()).collect();
        write_plots(
            &dir,
            log.metadata.get("scene").map_or("run", String::as_str),
            &series.t,
            &joints,
            &series.values[..n],
            &series.values[n..],
            if measured {
                ", from encoders and forward kinematics"
            } else {
                ""
            },
        )?;
    }
    Ok((path, report))
}
