//! The run's primary log: an MCAP file (`run.mcap`), one channel per stream, JSON
//! messages described by JSON schemas, so that Foxglove opens and plots it and any MCAP
//! reader (the Python `mcap` package, the `mcap` CLI) reads it. Written off the control
//! loops (by the telemetry sink), unchunked, and handed to the OS every [`FLUSH_EVERY`]
//! ticks and at a fault: after kill -9 the log is readable up to its last whole record by
//! a reader that tolerates a missing footer (`mcap::read::Options::IgnoreEndMagic`; Python
//! `StreamReader`). Unchunked because the writer keeps an index entry per chunk for the
//! summary: at one chunk per 50 ticks that grew to 48 MB in 10 h; without chunks its memory
//! stays fixed (the file has no chunk index, so a viewer scans it once to seek).
//!
//! Channels (all times `t` in s of the run's clock; every value SI):
//! - `/joints/commanded`, `/joints/measured`: `{t, tick, name: [..], position: [..]}`
//! - `/gripper/commanded`, `/gripper/measured`: `{t, position: [x, y, z], drift: [dx, dy, dz],
//!   drift_norm}` in the world frame, drift from the start point (m)
//! - `/tasks/outputs`: `{t, <task>.<output>: value, ...}` (the suture's `drift`, ...)
//! - `/solver`: `{t, tick, status, active_rows, solve_us}`
//! - `/operating_state`: `{t, state, reason}`, on each change (CRTK: ENABLED, DISABLED, FAULT)
//! - `/faults`: `{t, message}`
//!
//! [`read`] reads such a log back (the messages of every complete chunk, a killed run's
//! too), for `fulcrum report`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use serde_json::{json, Map, Value};

/// Ticks between two hand-overs of the log to the OS: what a killed run can lose at most
/// (0.5 s at 100 Hz).
pub const FLUSH_EVERY: u64 = 50;

/// The file name of the log in a run's folder.
pub const FILE_NAME: &str = "run.mcap";

/// What the log holds, fixed at the start.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    /// Joint names, in state order.
    pub joints: Vec<String>,
    /// Task output names (`task.output`), in the order of [`TickLog::outputs`].
    pub outputs: Vec<String>,
    /// The SI unit of each joint (`m` or `rad`).
    pub joint_units: Vec<String>,
    /// Whether there are measured joints (a run with a backend).
    pub measured: bool,
    /// The scene's name (the log's metadata).
    pub scene: String,
}

/// One optimizer tick.
#[derive(Clone, Debug)]
pub struct TickLog<'a> {
    /// Run time, s.
    pub t: f64,
    /// Tick number.
    pub tick: u64,
    /// Commanded (planned) joint positions, SI.
    pub commanded: &'a [f64],
    /// Measured joint positions, SI (runs with a backend).
    pub measured: Option<&'a [f64]>,
    /// Gripper position from the commanded joints, world, m.
    pub gripper: [f64; 3],
    /// Its drift from the start point, world, m.
    pub drift: [f64; 3],
    /// Gripper position from the measured joints and its drift, world, m.
    pub gripper_measured: Option<([f64; 3], [f64; 3])>,
    /// Solve status (`solved`, `infeasible`, `failed`, `over_budget`, `fault`, `final`).
    pub status: &'a str,
    /// Active rows at the answer.
    pub active_rows: usize,
    /// Solver wall time, µs.
    pub solve_us: f64,
    /// Task outputs, in [`Layout::outputs`] order.
    pub outputs: &'a [f64],
}

/// An open run log.
pub struct RunLog {
    w: mcap::Writer<BufWriter<File>>,
    layout: Layout,
    commanded: u16,
    measured: Option<u16>,
    gripper: u16,
    gripper_measured: Option<u16>,
    outputs: u16,
    solver: u16,
    state: u16,
    faults: u16,
    events: u16,
    input: u16,
    seq: u32,
    ticks: u64,
    last_state: Option<String>,
}

fn err(e: impl std::fmt::Display) -> String {
    format!("{FILE_NAME}: {e}")
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn numbers(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}

impl RunLog {
    /// Creates `path` and declares the channels.
    pub fn create(path: &Path, layout: Layout) -> Result<Self, String> {
        let file = File::create(path).map_err(err)?;
        let opts = mcap::WriteOptions::new()
            .compression(None)
            // Unchunked: the writer then keeps no per-chunk index, whose memory grew with
            // the run (48 MB after 10 h at one chunk per 50 ticks), and a killed run's log
            // reads up to its last whole record.
            .use_chunks(false)
            .profile("")
            .library(concat!("fulcrum ", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(BufWriter::new(file)).map_err(err)?;
        let n = layout.joints.len();
        let channel = |w: &mut mcap::Writer<BufWriter<File>>,
                       topic: &str,
                       schema_name: &str,
                       schema: Value|
         -> Result<u16, String> {
            let text = serde_json::to_vec(&schema).map_err(err)?;
            let sid = w
                .add_schema(schema_name, "jsonschema", &text)
                .map_err(err)?;
            w.add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(err)
        };
        let joints_schema = json!({
            "type": "object", "title": "fulcrum.JointState",
            "description": "joint positions, SI (m, rad), in state order",
            "properties": {"t": {"type": "number"}, "tick": {"type": "integer"},
                "name": {"type": "array", "items": {"type": "string"}}, "position": numbers(n)},
        });
        let gripper_schema = json!({
            "type": "object", "title": "fulcrum.Gripper",
            "description": "the gripper origin in the world frame and its drift from the start point, m",
            "properties": {"t": {"type": "number"}, "position": numbers(3), "drift": numbers(3),
                "drift_norm": {"type": "number"}},
        });
        let commanded = channel(
            &mut w,
            "/joints/commanded",
            "fulcrum.JointState",
            joints_schema.clone(),
        )?;
        let measured = if layout.measured {
            Some(channel(
                &mut w,
                "/joints/measured",
                "fulcrum.JointState",
                joints_schema,
            )?)
        } else {
            None
        };
        let gripper = channel(
            &mut w,
            "/gripper/commanded",
            "fulcrum.Gripper",
            gripper_schema.clone(),
        )?;
        let gripper_measured = if layout.measured {
            Some(channel(
                &mut w,
                "/gripper/measured",
                "fulcrum.Gripper",
                gripper_schema,
            )?)
        } else {
            None
        };
        let mut props = Map::new();
        props.insert("t".into(), json!({"type": "number"}));
        for o in &layout.outputs {
            props.insert(o.clone(), json!({"type": "number"}));
        }
        let outputs = channel(
            &mut w,
            "/tasks/outputs",
            "fulcrum.TaskOutputs",
            json!({"type": "object", "title": "fulcrum.TaskOutputs",
                "description": "task telemetry outputs, SI", "properties": props}),
        )?;
        let solver = channel(
            &mut w,
            "/solver",
            "fulcrum.Solve",
            json!({"type": "object", "title": "fulcrum.Solve", "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "status": {"type": "string"}, "active_rows": {"type": "integer"},
                "solve_us": {"type": "number"}}}),
        )?;
        let state = channel(
            &mut w,
            "/operating_state",
            "fulcrum.OperatingState",
            json!({"type": "object", "title": "fulcrum.OperatingState", "properties": {
                "t": {"type": "number"}, "state": {"type": "string"}, "reason": {"type": "string"}}}),
        )?;
        let faults = channel(
            &mut w,
            "/faults",
            "fulcrum.Fault",
            json!({"type": "object", "title": "fulcrum.Fault", "properties": {
                "t": {"type": "number"}, "message": {"type": "string"}}}),
        )?;
        let events = channel(
            &mut w,
            "/events",
            "fulcrum.ParameterChange",
            json!({"type": "object", "title": "fulcrum.ParameterChange", "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "task": {"type": "string"}, "parameter": {"type": "string"},
                "value": {"type": "string"}, "applied": {"type": "boolean"},
                "result": {"type": "string"}}}),
        )?;
        let input = channel(
            &mut w,
            "/input",
            "fulcrum.OperatorCommand",
            json!({"type": "object", "title": "fulcrum.OperatorCommand",
                "description": "an operator command as it arrived (before the runtime's checks): twist [v; w] in m/s and rad/s in `frame`; null for a non-finite value (refused by the checks); replayed by [input] source = \"recorded\" with this log as its file",
                "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "linear": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
                "angular": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
                "frame": {"type": "string"}, "clutch": {"type": "boolean"}, "deadman": {"type": "boolean"}}}),
        )?;
        let mut meta = BTreeMap::new();
        meta.insert("scene".to_string(), layout.scene.clone());
        meta.insert("joints".to_string(), layout.joints.join(","));
        meta.insert("joint_units".to_string(), layout.joint_units.join(","));
        meta.insert("units".to_string(), "SI: m, rad, s".to_string());
        meta.insert("measured".to_string(), layout.measured.to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "fulcrum.run".into(),
            metadata: meta,
        })
        .map_err(err)?;
        Ok(RunLog {
            w,
            layout,
            commanded,
            measured,
            gripper,
            gripper_measured,
            outputs,
            solver,
            state,
            faults,
            events,
            input,
            seq: 0,
            ticks: 0,
            last_state: None,
        })
    }

    fn put(&mut self, channel: u16, t: f64, v: &Value) -> Result<(), String> {
        let data = serde_json::to_vec(v).map_err(err)?;
        self.seq = self.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.seq,
                    log_time: ns(t),
                    publish_time: ns(t),
                },
                &data,
            )
            .map_err(err)
    }

    /// Logs one tick on every tick channel; hands the log to the OS every [`FLUSH_EVERY`]
    /// ticks.
    pub fn tick(&mut self, k: &TickLog<'_>) -> Result<(), String> {
        let norm = |d: &[f64; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let v =
            json!({"t": k.t, "tick": k.tick, "name": self.layout.joints, "position": k.commanded});
        self.put(self.commanded, k.t, &v)?;
        if let (Some(ch), Some(m)) = (self.measured, k.measured) {
            let v = json!({"t": k.t, "tick": k.tick, "name": self.layout.joints, "position": m});
            self.put(ch, k.t, &v)?;
        }
        let v = json!({"t": k.t, "position": k.gripper, "drift": k.drift, "drift_norm": norm(&k.drift)});
        self.put(self.gripper, k.t, &v)?;
        if let (Some(ch), Some((p, d))) = (self.gripper_measured, k.gripper_measured) {
            let v = json!({"t": k.t, "position": p, "drift": d, "drift_norm": norm(&d)});
            self.put(ch, k.t, &v)?;
        }
        let mut o = Map::new();
        o.insert("t".into(), json!(k.t));
        for (name, x) in self.layout.outputs.iter().zip(k.outputs) {
            o.insert(name.clone(), json!(x));
        }
        self.put(self.outputs, k.t, &Value::Object(o))?;
        let v = json!({"t": k.t, "tick": k.tick, "status": k.status,
            "active_rows": k.active_rows, "solve_us": k.solve_us});
        self.put(self.solver, k.t, &v)?;
        self.ticks += 1;
        if self.ticks.is_multiple_of(FLUSH_EVERY) {
            self.w.flush().map_err(err)?;
        }
        Ok(())
    }

    /// Logs the operating state when it changed.
    pub fn state(&mut self, t: f64, state: &str, reason: &str) -> Result<(), String> {
        if self.last_state.as_deref() == Some(state) {
            return Ok(());
        }
        self.last_state = Some(state.to_string());
        let v = json!({"t": t, "state": state, "reason": reason});
        self.put(self.state, t, &v)
    }

    /// Logs a fault (and hands the log to the OS: the fault is on disk at once).
    pub fn fault(&mut self, t: f64, message: &str) -> Result<(), String> {
        self.state(t, "FAULT", message)?;
        let v = json!({"t": t, "message": message});
        self.put(self.faults, t, &v)?;
        self.w.flush().map_err(err)
    }

    /// Logs a live parameter change, applied (`result` = the value in force) or refused
    /// (`result` = why), and hands the log to the OS at once.
    #[allow(clippy::too_many_arguments)]
    pub fn event(
        &mut self,
        t: f64,
        tick: u64,
        task: &str,
        parameter: &str,
        value: &str,
        applied: bool,
        result: &str,
    ) -> Result<(), String> {
        let v = json!({"t": t, "tick": tick, "task": task, "parameter": parameter,
            "value": value, "applied": applied, "result": result});
        self.put(self.events, t, &v)?;
        self.w.flush().map_err(err)
    }

    /// Logs an operator command as it arrived at tick `tick` (non-finite values as null).
    pub fn input(
        &mut self,
        t: f64,
        tick: u64,
        twist: &[f64; 6],
        frame: &str,
        clutch: bool,
        deadman: bool,
    ) -> Result<(), String> {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let v = json!({"t": t, "tick": tick,
            "linear": [num(twist[0]), num(twist[1]), num(twist[2])],
            "angular": [num(twist[3]), num(twist[4]), num(twist[5])],
            "frame": frame, "clutch": clutch, "deadman": deadman});
        self.put(self.input, t, &v)
    }

    /// Writes the summary section (statistics) and the footer.
    pub fn finish(&mut self) -> Result<(), String> {
        self.w.finish().map(|_| ()).map_err(err)
    }
}

/// A message read back: its topic, time (s) and JSON.
#[derive(Clone, Debug)]
pub struct Logged {
    /// Channel topic.
    pub topic: String,
    /// Log time, s.
    pub t: f64,
    /// The message.
    pub value: Value,
}

/// What [`read`] found.
#[derive(Clone, Debug, Default)]
pub struct ReadBack {
    /// Every whole message, in file order.
    pub messages: Vec<Logged>,
    /// Whether the file ended before its footer (a run killed, or still writing): the
    /// messages are those before the cut.
    pub truncated: bool,
    /// The run's metadata (`scene`, `joints`, `units`).
    pub metadata: BTreeMap<String, String>,
}

/// Reads a run log, a killed run's too (up to its last whole record).
pub fn read(path: &Path) -> Result<ReadBack, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = ReadBack::default();
    let complete = mcap::MessageStream::new(&bytes).is_ok()
        && bytes.ends_with(mcap::MAGIC)
        && mcap::Summary::read(&bytes).is_ok();
    out.truncated = !complete;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?;
    for m in stream {
        let Ok(m) = m else {
            // A record cut by the end of a killed run's file: what came before stands.
            out.truncated = true;
            break;
        };
        let value: Value = serde_json::from_slice(&m.data)
            .map_err(|e| format!("{}: message on {}: {e}", path.display(), m.channel.topic))?;
        out.messages.push(Logged {
            topic: m.channel.topic.clone(),
            t: m.log_time as f64 * 1e-9,
            value,
        });
    }
    if let Ok(records) = mcap::read::LinearReader::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    ) {
        // A cut record is an error the reader repeats: stop at the first one.
        for r in records {
            match r {
                Ok(mcap::records::Record::Metadata(m)) if m.name == "fulcrum.run" => {
                    out.metadata = m.metadata;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    Ok(out)
}
