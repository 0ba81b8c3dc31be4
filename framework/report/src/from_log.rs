//! The report of a run re-made from its log alone (run.mcap; `fulcrum report
//! RUN_DIR_OR_MCAP`), so that a log from a real robot, or a run killed before its stop, is
//! studied with the same tools. Writes `report.json` and the plots into the output folder
//! (default: the log's folder). What is not a log is refused, saying what it is (an empty
//! file, other bytes, a FIFO or a device, a folder without run.mcap, more than
//! [`fulcrum_log::MAX_LOG_BYTES`]). A killed run's log is read up to its last whole record
//! and then repaired ([`fulcrum_log::repair`]: completed in place, so that every MCAP
//! reader opens it), unless told not to or a run still writes it. A damaged log is read
//! around its damage: the report is made from what was recovered, lists each damaged
//! region (`damage`), and the command exits with [`EXIT_DAMAGED`].

use std::path::{Path, PathBuf};

use fulcrum_core::Motion;
use fulcrum_log::{grouped, Logged, ReadBack, Repair};
use fulcrum_runtime::Decimated;
use serde_json::{json, Map, Value};

use crate::{write_plots, PLOT_POINTS};

/// The exit code of `fulcrum report` when the report was made from a damaged log (0: from
/// a complete log or a killed run's; 2: refused, no report).
pub const EXIT_DAMAGED: u8 = 6;

/// The damaged regions report.json lists (the count and the bytes of all are there too).
const DAMAGE_LISTED: usize = 100;

/// The damaged regions the command prints.
const DAMAGE_PRINTED: usize = 10;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// The log a path names: a run folder's run.mcap, or the file itself.
fn log_file(input: &Path) -> Result<PathBuf, String> {
    if !input.is_dir() {
        return Ok(input.to_path_buf());
    }
    let file = input.join(fulcrum_log::FILE_NAME);
    if std::fs::symlink_metadata(&file).is_err() {
        return Err(format!(
            "{}: a folder without a {}: not a run's folder (give a run folder or an MCAP file)",
            input.display(),
            fulcrum_log::FILE_NAME
        ));
    }
    Ok(file)
}

/// Whether a run holds the folder of `file` (`fulcrum run` flocks its `.fulcrum-run.lock`
/// while it writes; `OutDir::take`): its log is being written and is not repaired under it.
fn run_writes(file: &Path) -> bool {
    let lock = file.with_file_name(".fulcrum-run.lock");
    let Ok(f) = std::fs::File::open(lock) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::io::AsRawFd;
        // SAFETY: the descriptor of `f`, open for the call; a lock taken here is released
        // when `f` is closed, at the end of this function.
        unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) != 0 }
    }
    #[cfg(not(unix))]
    {
        drop(f);
        false
    }
}

/// Completes a killed run's log in place, if allowed and no run writes it; says what
/// happened.
fn repair(file: &Path, allowed: bool) -> Value {
    let not = |why: String| json!({"repaired": false, "why": why});
    if !allowed {
        return not("--no-repair: the file is left as it was".into());
    }
    if run_writes(file) {
        return not(
            "a run is writing it (its folder is locked): the file is left as it was".into(),
        );
    }
    match fulcrum_log::repair(file) {
        Ok(
            r @ Repair::Completed {
                kept,
                dropped,
                added,
                messages,
            },
        ) => json!({"repaired": true, "kept_bytes": kept, "dropped_bytes": dropped,
            "added_bytes": added, "messages": messages, "note": r.to_string()}),
        Ok(Repair::Complete { .. }) => {
            not("it was complete when the repair read it (the run ended meanwhile)".into())
        }
        Err(e) => not(e),
    }
}

fn is_tick(m: &Logged) -> bool {
    m.topic == "/solver" && m.value["status"].as_str() != Some("final")
}

/// Each damaged region for report.json, with the ticks read after it (one backward pass).
fn damage(log: &ReadBack) -> Vec<Value> {
    let mut ticks_after = vec![0u64; log.damage.len()];
    let (mut ticks, mut i) = (0u64, log.messages.len());
    for (k, d) in log.damage.iter().enumerate().rev() {
        while i > d.messages_before {
            i -= 1;
            ticks += u64::from(is_tick(&log.messages[i]));
        }
        ticks_after[k] = ticks;
    }
    log.damage
        .iter()
        .zip(ticks_after)
        .take(DAMAGE_LISTED)
        .map(|(d, ticks)| {
            json!({"offset": d.offset, "skipped_bytes": d.skipped, "problem": d.problem.to_string(),
                "messages_after": d.messages_after, "ticks_after": ticks})
        })
        .collect()
}

/// Re-makes the report; returns report.json's path and its content. `repair_allowed`:
/// complete a killed run's log in place (unless a run still writes it).
pub fn report(
    input: &Path,
    out: Option<&Path>,
    no_plots: bool,
    repair_allowed: bool,
) -> Result<(PathBuf, Value), String> {
    let file = log_file(input)?;
    let log = fulcrum_log::read(&file)?;
    let repaired = if log.truncated && log.damage.is_empty() {
        repair(&file, repair_allowed)
    } else {
        Value::Null
    };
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
        "messages_read": log.messages.len(),
        "damaged": !log.damage.is_empty() || log.crc_mismatch.is_some(),
        "damage_regions": log.damage.len(),
        "damage_bytes": log.damage.iter().map(|d| d.skipped).sum::<u64>(),
        "damage": damage(&log),
        "crc_mismatch": log.crc_mismatch.map(|(stored, computed)| json!({"stored": stored, "computed": computed})),
        "tail_bytes": log.tail_bytes,
        "repair": repaired,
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

/// What `fulcrum report` says beside the report, and its exit code.
#[derive(Clone, Debug, Default)]
pub struct Findings {
    /// Lines for stdout (the repair).
    pub notes: Vec<String>,
    /// Lines for stderr (the damage).
    pub warnings: Vec<String>,
    /// 0, or [`EXIT_DAMAGED`].
    pub exit_code: u8,
}

/// What a report (of [`report`]) found beyond its figures: a repair, damage.
pub fn findings(r: &Value) -> Findings {
    let mut f = Findings::default();
    let rep = &r["repair"];
    if rep["repaired"] == true {
        f.notes.push(format!(
            "the run was killed: its log is {}",
            rep["note"].as_str().unwrap_or("repaired")
        ));
    } else if let Some(why) = rep["why"].as_str() {
        f.notes.push(format!(
            "not repaired ({why}); readers that need the footer do not open it"
        ));
    }
    if r["damaged"] != true {
        return f;
    }
    f.exit_code = EXIT_DAMAGED;
    let n = r["damage_regions"].as_u64().unwrap_or(0);
    let count = |v: &Value| grouped(v.as_u64().unwrap_or(0));
    if n == 0 {
        let c = &r["crc_mismatch"];
        f.warnings.push(format!(
            "damaged log: no record is broken, but the data section does not match the CRC of \
             its DataEnd record (stored {:#010x}, computed {:#010x}): a byte changed inside a record",
            c["stored"].as_u64().unwrap_or(0),
            c["computed"].as_u64().unwrap_or(0)
        ));
    } else {
        f.warnings.push(format!(
            "damaged log: {} damaged region(s), {} bytes skipped; the report is made from the {} \
             messages read around them",
            grouped(n),
            count(&r["damage_bytes"]),
            count(&r["messages_read"])
        ));
    }
    for d in r["damage"]
        .as_array()
        .into_iter()
        .flatten()
        .take(DAMAGE_PRINTED)
    {
        f.warnings.push(format!(
            "  damaged at byte {} ({}), {} bytes skipped, {} messages ({} ticks) read after it",
            count(&d["offset"]),
            d["problem"].as_str().unwrap_or("?"),
            count(&d["skipped_bytes"]),
            count(&d["messages_after"]),
            count(&d["ticks_after"])
        ));
    }
    if n > DAMAGE_PRINTED as u64 {
        f.warnings.push(format!(
            "  ... and {} more (report.json lists up to {DAMAGE_LISTED})",
            grouped(n - DAMAGE_PRINTED as u64)
        ));
    }
    f.warnings.push(format!(
        "report made from a damaged log (exit {EXIT_DAMAGED})"
    ));
    f
}
