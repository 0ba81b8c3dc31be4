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
use serde_json::{json, Map, Value};

use crate::{common_fields, write_plots, Counts, Figures, PlotData, SutureTick, TickValues};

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

/// `N` numbers as logged: a non-finite value (JSON null) or a missing one is NaN, as it
/// was in the run.
fn fixed<const N: usize>(v: &Value) -> [f64; N] {
    let mut out = [f64::NAN; N];
    if let Some(a) = v.as_array() {
        for (o, x) in out.iter_mut().zip(a) {
            *o = x.as_f64().unwrap_or(f64::NAN);
        }
    }
    out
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
    let dir = report_dir(&file, out)?;
    let layout = layout_of(&log);
    let meta = |key: &str| log.metadata.get(key).and_then(|v| v.parse::<f64>().ok());
    let Replay {
        figures,
        statuses,
        ticks_run,
        last_t,
        faults,
        ..
    } = replay(&log, &layout, no_plots);
    let suture = layout
        .suture_task
        .as_deref()
        .map(|t| (t, layout.suture_frame.as_str()));
    let common = common_fields(
        Counts {
            scene: log.metadata.get("scene").map_or("", String::as_str),
            // A log that does not say how long its run was to be (before the metadata
            // said it) has the ticks it holds.
            ticks: meta("ticks")
                .filter(|t| *t > 0.0)
                .map_or(ticks_run, |t| t as u64),
            ticks_run,
            dt: meta("dt").unwrap_or(f64::NAN),
            status_counts: statuses,
            outputs: &layout.outputs,
            suture,
        },
        &figures,
        &layout.joints,
        layout.with_backend,
    );
    let mut report = log_fields(&file, &log, last_t, faults, repaired);
    if let Value::Object(r) = &mut report {
        r.extend(common);
        // Written as the run closed: a killed run's log has none.
        if let Some(m) = log.messages.iter().rev().find(|m| m.topic == "/levels") {
            r.insert("levels_at_end".into(), m.value["levels"].clone());
        }
    }
    let path = dir.join("report.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&report).unwrap_or_default(),
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    if !no_plots && !figures.series.t.is_empty() {
        write_plots(
            &dir,
            &PlotData::of(
                log.metadata.get("scene").map_or("run", String::as_str),
                &figures,
                &layout.joints,
                &layout.outputs,
                suture,
                layout.with_backend,
            ),
        )?;
    }
    Ok((path, report))
}

/// The output folder (`out`, or the log's own), created if need be.
fn report_dir(file: &Path, out: Option<&Path>) -> Result<PathBuf, String> {
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => file
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    };
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    Ok(dir)
}

/// report.json's fields about the log itself: how complete it is, its faults, its damage
/// and its repair.
fn log_fields(
    file: &Path,
    log: &ReadBack,
    last_t: f64,
    faults: Vec<Value>,
    repaired: Value,
) -> Value {
    json!({
        "log": file.display().to_string(),
        "complete": !log.truncated,
        "last_t": last_t,
        "faults": faults,
        "messages_read": log.messages.len(),
        "damaged": !log.damage.is_empty() || log.crc_mismatch.is_some(),
        "damage_regions": log.damage.len(),
        "damage_bytes": log.damage.iter().map(|d| d.skipped).sum::<u64>(),
        "damage": damage(log),
        "crc_mismatch": log.crc_mismatch.map(|(stored, computed)| json!({"stored": stored, "computed": computed})),
        "tail_bytes": log.tail_bytes,
        "repair": repaired,
    })
}

/// What a log's metadata says of its run: the joints, the outputs, the suture task and
/// where its frame's pose was logged, and whether a backend measured the joints.
struct Layout {
    /// The joints the log names (`joints` is shorter where the units list fewer).
    n: usize,
    joints: Vec<(String, Motion)>,
    outputs: Vec<String>,
    suture_task: Option<String>,
    suture_frame: String,
    suture_cmd_topic: &'static str,
    suture_meas_topic: &'static str,
    with_backend: bool,
}

fn layout_of(log: &ReadBack) -> Layout {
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
    let joints: Vec<(String, Motion)> =
        names.iter().cloned().zip(motions.iter().copied()).collect();
    let outputs: Vec<String> = log
        .metadata
        .get("outputs")
        .filter(|o| !o.is_empty())
        .map(|o| o.split(',').map(str::to_string).collect())
        .unwrap_or_default();
    // The suture task, and the channels that hold its frame's pose.
    let suture_task = log.metadata.get("suture_task").cloned();
    let suture_frame = log
        .metadata
        .get("suture_frame")
        .cloned()
        .unwrap_or_default();
    let suture_topic = log
        .metadata
        .get("suture_topic")
        .map_or("/gripper", String::as_str);
    let (suture_cmd_topic, suture_meas_topic) = if suture_topic == "/suture" {
        ("/suture/commanded", "/suture/measured")
    } else {
        ("/gripper/commanded", "/gripper/measured")
    };
    Layout {
        n,
        joints,
        outputs,
        suture_task,
        suture_frame,
        suture_cmd_topic,
        suture_meas_topic,
        with_backend: log.metadata.get("measured").is_some_and(|m| m == "true"),
    }
}

/// The values of the tick being read, from its messages before its `/solver`.
struct Tick {
    state: String,
    q: Vec<f64>,
    t: f64,
    drift_cmd: [f64; 3],
    drift_meas: [f64; 3],
    rot_cmd: [f64; 9],
    rot_meas: [f64; 9],
    outputs: Vec<f64>,
}

impl Tick {
    fn new(outputs: usize) -> Self {
        Tick {
            state: "DISABLED".to_string(),
            q: Vec::new(),
            t: 0.0,
            drift_cmd: [f64::NAN; 3],
            drift_meas: [f64::NAN; 3],
            rot_cmd: [f64::NAN; 9],
            rot_meas: [f64::NAN; 9],
            outputs: vec![f64::NAN; outputs],
        }
    }

    /// Takes in `m` if it is one of a tick's messages before its `/solver`; false if not.
    fn take(&mut self, m: &Logged, layout: &Layout) -> bool {
        let v = &m.value;
        match m.topic.as_str() {
            "/joints/commanded" => {
                self.q = floats(&v["position"]);
                self.q.resize(layout.n, f64::NAN);
                self.t = m.t;
            }
            topic if topic == layout.suture_cmd_topic => {
                self.drift_cmd = fixed(&v["drift"]);
                self.rot_cmd = fixed(&v["rotation"]);
            }
            topic if topic == layout.suture_meas_topic => {
                self.drift_meas = fixed(&v["drift"]);
                self.rot_meas = fixed(&v["rotation"]);
            }
            "/tasks/outputs" => {
                for (o, name) in self.outputs.iter_mut().zip(&layout.outputs) {
                    *o = v[name.as_str()].as_f64().unwrap_or(f64::NAN);
                }
            }
            "/operating_state" => {
                if let Some(s) = v["state"].as_str() {
                    self.state = s.to_string();
                }
            }
            _ => return false,
        }
        true
    }
}

/// What a log's messages add up to: the run's figures and counts.
struct Replay {
    figures: Figures,
    statuses: Map<String, Value>,
    ticks_run: u64,
    last_t: f64,
    faults: Vec<Value>,
    // The record of the state a FAULT left the robot in (status `fault`, written after
    // the last tick and followed by the run's fault) is not a tick: the run's counts leave
    // it out, and so does this reading.
    last_was_fault: bool,
}

/// Reads the log's messages in order, each tick closed by its `/solver` message.
fn replay(log: &ReadBack, layout: &Layout, no_plots: bool) -> Replay {
    // The run's figures by the function the run's summary uses, from the values it logged.
    let mut r = Replay {
        figures: Figures::new(
            layout.n,
            layout.outputs.len(),
            layout.suture_task.is_some(),
            !no_plots,
        ),
        statuses: Map::new(),
        ticks_run: 0,
        last_t: 0.0,
        faults: Vec::new(),
        last_was_fault: false,
    };
    // A tick's messages arrive in order: the operating state when it changed, joints,
    // gripper, outputs, then /solver, which closes the tick.
    let mut tick = Tick::new(layout.outputs.len());
    for m in &log.messages {
        if tick.take(m, layout) {
            continue;
        }
        match m.topic.as_str() {
            "/solver" => r.close_tick(m, &tick, layout),
            "/faults" => {
                r.faults.push(m.value.clone());
                r.figures.faulted = true;
                if std::mem::take(&mut r.last_was_fault) {
                    r.ticks_run = r.ticks_run.saturating_sub(1);
                    count(&mut r.statuses, "fault", -1);
                }
            }
            _ => {}
        }
    }
    r
}

impl Replay {
    /// A tick's `/solver` message: the tick's values into the figures, its status counted.
    fn close_tick(&mut self, m: &Logged, tick: &Tick, layout: &Layout) {
        let v = &m.value;
        self.last_t = m.t;
        let s = v["status"].as_str().unwrap_or("?");
        self.figures.observe(&TickValues {
            t: tick.t,
            setpoint: &tick.q,
            suture: layout.suture_task.is_some().then_some(SutureTick {
                drift_cmd: tick.drift_cmd,
                drift_meas: layout.with_backend.then_some(tick.drift_meas),
                rotation_cmd: tick.rot_cmd,
                rotation_meas: layout.with_backend.then_some(tick.rot_meas),
            }),
            outputs: &tick.outputs,
            status: s,
            state: &tick.state,
            solve_us: v["solve_us"].as_f64().unwrap_or(f64::NAN),
        });
        // The kinematic run's last row is the final state, not a solve.
        self.last_was_fault = s == "fault";
        if s != "final" {
            self.ticks_run += 1;
            count(&mut self.statuses, s, 1);
        }
    }
}

/// Adds `by` to the count of status `s`; a count that falls to 0 is removed.
fn count(statuses: &mut Map<String, Value>, s: &str, by: i64) {
    let c = statuses.get(s).and_then(Value::as_i64).unwrap_or(0) + by;
    if c > 0 {
        statuses.insert(s.to_string(), json!(c));
    } else {
        statuses.remove(s);
    }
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
