//! The run's primary log: an MCAP file (`run.mcap`), one channel per stream, JSON
//! messages described by JSON schemas, so that Foxglove opens and plots it and any MCAP
//! reader (the Python `mcap` package, the `mcap` CLI) reads it. The format is written and
//! read here, by our own code (`format`, `scan`; <https://mcap.dev/spec>), not by a
//! dependency. Written off the control loops (by the telemetry sink), unchunked and
//! uncompressed, and handed to the OS at its start, every [`FLUSH_EVERY`] ticks, at a fault
//! and at an event: after kill -9 the log is whole up to its last whole record. Unchunked
//! because a chunked writer keeps an index entry per chunk for the summary (48 MB after
//! 10 h at one chunk per 50 ticks); this writer keeps one counter per channel, whatever the
//! run's length (the file has no chunk index, so a viewer scans it once to seek).
//! [`RunLog::finish`] ends the file as the spec says: DataEnd with the data section's
//! CRC, the summary section (schemas, channels, statistics, metadata index), summary
//! offsets, the footer with its CRC, the closing magic.
//!
//! Channels (all times `t` in s of the run's clock; every value SI):
//! - `/joints/commanded`, `/joints/measured`: `{t, tick, name: [..], position: [..]}`; the
//!   commanded ones with `velocity: [..]`, the joint rates ṡ the tick commanded (the next
//!   tick's position is `position + velocity · dt`)
//! - `/gripper/commanded`, `/gripper/measured`: `{t, position: [x, y, z], drift: [dx, dy, dz],
//!   drift_norm, rotation: [r11, r12, .., r33]}` in the world frame, drift from the start point
//!   (m), rotation the gripper's orientation `R_world_gripper`, row-major
//! - `/suture/commanded`, `/suture/measured`: as `/gripper/*`, of the suture task's frame,
//!   in a scene whose suture task is about another frame than the gripper (the metadata's
//!   `suture_topic` says which channels hold it: `/gripper` or `/suture`)
//! - `/tasks/outputs`: `{t, <task>.<output>: value, ...}` (the suture's `drift`, ...)
//! - `/solver`: `{t, tick, status, active_rows, active: {<task>: rows, ...}, solve_us}`
//!   (`active`: per task with inequality rows, cones or bounds, its rows active at the
//!   answer)
//! - `/operating_state`: `{t, state, reason}`, on each change (CRTK: ENABLED, DISABLED, FAULT)
//! - `/faults`: `{t, message}`
//! - `/events`: live parameter changes; `/input`: operator commands as they arrived
//!
//! [`read`] reads a log back for `fulcrum report` and the recorded input source: a
//! complete log; a killed run's (`truncated`, every whole record before the cut); a
//! damaged one (each damaged region listed in [`ReadBack::damage`], reading resumed at the
//! next plausible record). It refuses what is not a log (an empty file, other bytes, a
//! FIFO or a device, more than [`MAX_LOG_BYTES`]) with a message saying what it found.
//! [`repair`] completes a killed run's log in place (summary and footer appended to its
//! whole records), so that every MCAP reader opens it by default.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde_json::{json, Map, Value};

mod crc32;
mod format;
mod load;
mod repair;
mod scan;
#[cfg(test)]
mod tests;

use format::{Channel, MetadataIndex, Out, Schema, Stats, Summary};
pub use load::MAX_LOG_BYTES;
pub use repair::{repair, Repair};
pub use scan::Problem;

/// Ticks between two hand-overs of the log to the OS: what a killed run can lose at most
/// (0.5 s at 100 Hz).
pub const FLUSH_EVERY: u64 = 50;

/// The file name of the log in a run's folder.
pub const FILE_NAME: &str = "run.mcap";

/// The Header record's `library`.
const LIBRARY: &str = concat!("fulcrum ", env!("CARGO_PKG_VERSION"));

/// What the log holds, fixed at the start.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    /// Joint names, in state order.
    pub joints: Vec<String>,
    /// Task output names (`task.output`), in the order of [`TickLog::outputs`].
    pub outputs: Vec<String>,
    /// The tasks with inequality rows, cones or bounds, in the order of
    /// [`TickLog::task_active`].
    pub active_tasks: Vec<String>,
    /// The SI unit of each joint (`m` or `rad`).
    pub joint_units: Vec<String>,
    /// Whether there are measured joints (a run with a backend).
    pub measured: bool,
    /// The scene's name (the log's metadata).
    pub scene: String,
    /// The optimizer ticks the run is to have (the log's metadata `ticks`; 0: not said).
    pub ticks: u64,
    /// The optimizer period, s (the log's metadata `dt`; 0: not said).
    pub dt: f64,
    /// The scene's suture task, if it has one (the log's metadata `suture_task`,
    /// `suture_frame`, `suture_topic`).
    pub suture: Option<SutureLayout>,
    /// More of the run's metadata (the scene's text, its validated parameters, the
    /// tasks' rows), written into the `fulcrum.run` record beside the keys above.
    pub setup: BTreeMap<String, String>,
}

/// A scene's suture task as the log says it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SutureLayout {
    /// The task's name.
    pub task: String,
    /// Its frame's name.
    pub frame: String,
    /// Whether its frame is another than the gripper: its pose then has channels of its
    /// own (`/suture/commanded`, `/suture/measured`); else `/gripper/*` are its.
    pub own_channels: bool,
}

/// A frame's pose at one tick, as `/gripper/*` and `/suture/*` log it: its origin (world,
/// m), its drift from its start point (m), its orientation (row-major, to the world).
#[derive(Clone, Copy, Debug)]
pub struct PoseLog {
    /// Origin, world, m.
    pub position: [f64; 3],
    /// Drift from the start point, m.
    pub drift: [f64; 3],
    /// Orientation, row-major.
    pub rotation: [f64; 9],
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
    /// The joint rates the tick commanded, SI (m/s, rad/s).
    pub rates: &'a [f64],
    /// Measured joint positions, SI (runs with a backend).
    pub measured: Option<&'a [f64]>,
    /// Gripper position from the commanded joints, world, m.
    pub gripper: [f64; 3],
    /// Its drift from the start point, world, m.
    pub drift: [f64; 3],
    /// The gripper's orientation from the commanded joints, `R_world_gripper` row-major.
    pub rotation: [f64; 9],
    /// Gripper position from the measured joints and its drift, world, m.
    pub gripper_measured: Option<([f64; 3], [f64; 3])>,
    /// The gripper's orientation from the measured joints, row-major.
    pub rotation_measured: Option<[f64; 9]>,
    /// Solve status (`solved`, `infeasible`, `failed`, `over_budget`, `fault`, `final`).
    pub status: &'a str,
    /// Active rows at the answer.
    pub active_rows: usize,
    /// Per task of [`Layout::active_tasks`], its rows active at the answer.
    pub task_active: &'a [u32],
    /// Solver wall time, µs.
    pub solve_us: f64,
    /// Levels the tick solved.
    pub levels_reached: u8,
    /// Each priority level's residual `½‖W (A ṡ − b)‖²` at the rates commanded, in level
    /// order (empty for the final state).
    pub level_residuals: &'a [f64],
    /// Task outputs, in [`Layout::outputs`] order.
    pub outputs: &'a [f64],
    /// The suture frame's pose from the commanded joints (written when
    /// [`SutureLayout::own_channels`]).
    pub suture: Option<PoseLog>,
    /// The same from the measured joints (a run with a backend).
    pub suture_measured: Option<PoseLog>,
}

/// The channel ids of the streams.
struct Ids {
    commanded: u16,
    measured: Option<u16>,
    gripper: u16,
    gripper_measured: Option<u16>,
    suture: Option<u16>,
    suture_measured: Option<u16>,
    outputs: u16,
    solver: u16,
    state: u16,
    faults: u16,
    events: u16,
    input: u16,
    levels: u16,
}

/// An open run log. What it holds is fixed at [`RunLog::create`] (the schemas, the
/// channels, one message counter per channel, a buffer for one message): nothing grows
/// with the number of messages.
pub struct RunLog {
    out: Out<BufWriter<File>>,
    layout: Layout,
    ids: Ids,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    metadata: Vec<MetadataIndex>,
    stats: Stats,
    /// One message's JSON, reused.
    json: Vec<u8>,
    seq: u32,
    ticks: u64,
    last_state: Option<String>,
    finished: bool,
}

fn err(e: impl fmt::Display) -> String {
    format!("{FILE_NAME}: {e}")
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn numbers(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}

/// An operator command as it arrived, for the log's `/input` channel.
#[derive(Clone, Copy, Debug)]
pub struct Command<'a> {
    /// `[vx, vy, vz, wx, wy, wz]`, SI, in `frame`.
    pub twist: &'a [f64; 6],
    /// The command's frame name (`world`, `tool`, `camera`).
    pub frame: &'a str,
    /// Clutch open.
    pub clutch: bool,
    /// Deadman held.
    pub deadman: bool,
    /// Its tool, in a scene whose input drives several.
    pub tool: Option<&'a str>,
}

impl RunLog {
    /// Creates `path`, declares the channels and hands that to the OS (so that a run
    /// killed at once leaves a log that [`repair`] completes).
    pub fn create(path: &Path, layout: Layout) -> Result<Self, String> {
        // A file of its own, never written through a link planted in the folder.
        let file = fulcrum_types::file::create_output(path).map_err(err)?;
        let mut out = Out::new(BufWriter::new(file));
        let mut start = format::MAGIC.to_vec();
        format::header(&mut start, "", LIBRARY);
        out.put(&start).map_err(err)?;
        let mut log = RunLog {
            out,
            layout,
            ids: Ids {
                commanded: 0,
                measured: None,
                gripper: 0,
                gripper_measured: None,
                suture: None,
                suture_measured: None,
                outputs: 0,
                solver: 0,
                state: 0,
                faults: 0,
                events: 0,
                input: 0,
                levels: 0,
            },
            schemas: Vec::new(),
            channels: Vec::new(),
            metadata: Vec::new(),
            stats: Stats::default(),
            json: Vec::with_capacity(1024),
            seq: 0,
            ticks: 0,
            last_state: None,
            finished: false,
        };
        log.ids = log.declare()?;
        log.write_metadata()?;
        log.out.w.flush().map_err(err)?;
        Ok(log)
    }

    /// Writes a channel (and its schema, the first time it is used) and returns its id.
    fn channel(&mut self, topic: &str, schema_name: &str, schema: &Value) -> Result<u16, String> {
        let data = serde_json::to_vec(schema).map_err(err)?;
        let mut buf = Vec::new();
        let schema_id = match self
            .schemas
            .iter()
            .find(|s| s.name == schema_name && s.data == data)
        {
            Some(s) => s.id,
            None => {
                let s = Schema {
                    id: self.schemas.len() as u16 + 1,
                    name: schema_name.into(),
                    encoding: "jsonschema".into(),
                    data,
                };
                format::schema(&mut buf, &s);
                self.schemas.push(s);
                self.schemas.len() as u16
            }
        };
        let c = Channel {
            id: self.channels.len() as u16 + 1,
            schema_id,
            topic: topic.into(),
            encoding: "json".into(),
            metadata: BTreeMap::new(),
        };
        format::channel(&mut buf, &c);
        self.out.put(&buf).map_err(err)?;
        let id = c.id;
        self.channels.push(c);
        self.stats.counts.push(0);
        Ok(id)
    }

    /// Declares the channels of the layout.
    fn declare(&mut self) -> Result<Ids, String> {
        let n = self.layout.joints.len();
        let measured = self.layout.measured;
        let joints_schema = json!({
            "type": "object", "title": "fulcrum.JointState",
            "description": "joint positions, SI (m, rad), in state order; velocity (commanded only): the joint rates the tick commanded, SI (m/s, rad/s): the next tick's position is position + velocity * dt",
            "properties": {"t": {"type": "number"}, "tick": {"type": "integer"},
                "name": {"type": "array", "items": {"type": "string"}}, "position": numbers(n),
                "velocity": numbers(n)},
        });
        let gripper_schema = json!({
            "type": "object", "title": "fulcrum.Gripper",
            "description": "the gripper origin in the world frame and its drift from the start point, m; its orientation R_world_gripper, row-major",
            "properties": {"t": {"type": "number"}, "position": numbers(3), "drift": numbers(3),
                "drift_norm": {"type": "number"}, "rotation": numbers(9)},
        });
        let commanded = self.channel("/joints/commanded", "fulcrum.JointState", &joints_schema)?;
        let measured_id = if measured {
            Some(self.channel("/joints/measured", "fulcrum.JointState", &joints_schema)?)
        } else {
            None
        };
        let gripper = self.channel("/gripper/commanded", "fulcrum.Gripper", &gripper_schema)?;
        let gripper_measured = if measured {
            Some(self.channel("/gripper/measured", "fulcrum.Gripper", &gripper_schema)?)
        } else {
            None
        };
        let own = self.layout.suture.as_ref().is_some_and(|s| s.own_channels);
        let suture = if own {
            Some(self.channel("/suture/commanded", "fulcrum.Gripper", &gripper_schema)?)
        } else {
            None
        };
        let suture_measured = if own && measured {
            Some(self.channel("/suture/measured", "fulcrum.Gripper", &gripper_schema)?)
        } else {
            None
        };
        let mut props = Map::new();
        props.insert("t".into(), json!({"type": "number"}));
        for o in &self.layout.outputs {
            props.insert(o.clone(), json!({"type": "number"}));
        }
        let outputs = self.channel(
            "/tasks/outputs",
            "fulcrum.TaskOutputs",
            &json!({"type": "object", "title": "fulcrum.TaskOutputs",
                "description": "task telemetry outputs, SI", "properties": props}),
        )?;
        let mut active = Map::new();
        for t in &self.layout.active_tasks {
            active.insert(t.clone(), json!({"type": "integer"}));
        }
        let solver = self.channel(
            "/solver",
            "fulcrum.Solve",
            &json!({"type": "object", "title": "fulcrum.Solve", "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "status": {"type": "string"}, "active_rows": {"type": "integer"},
                "active": {"type": "object", "description": "per task with inequality rows, cones or bounds, its rows active at the answer", "properties": active},
                "solve_us": {"type": "number"},
                "levels_reached": {"type": "integer", "description": "priority levels the tick solved"},
                "level_residuals": {"type": "array", "items": {"type": "number"}, "description": "per priority level, in level order, its residual 1/2 |W (A sdot - b)|^2 at the rates commanded (empty for the final state)"}}}),
        )?;
        let levels = self.channel(
            "/levels",
            "fulcrum.Levels",
            &json!({"type": "object", "title": "fulcrum.Levels",
                "description": "each priority level at the run's end (written once, as it closes): its tasks, residual, whether its last tick solved it, and what held it back (summary.json levels_at_end)",
                "properties": {"t": {"type": "number"}, "levels": {"type": "array", "items": {"type": "object"}}}}),
        )?;
        let state = self.channel(
            "/operating_state",
            "fulcrum.OperatingState",
            &json!({"type": "object", "title": "fulcrum.OperatingState", "properties": {
                "t": {"type": "number"}, "state": {"type": "string"}, "reason": {"type": "string"}}}),
        )?;
        let faults = self.channel(
            "/faults",
            "fulcrum.Fault",
            &json!({"type": "object", "title": "fulcrum.Fault", "properties": {
                "t": {"type": "number"}, "message": {"type": "string"}}}),
        )?;
        let events = self.channel(
            "/events",
            "fulcrum.ParameterChange",
            &json!({"type": "object", "title": "fulcrum.ParameterChange", "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "task": {"type": "string"}, "parameter": {"type": "string"},
                "value": {"type": "string"}, "applied": {"type": "boolean"},
                "result": {"type": "string"}}}),
        )?;
        let input = self.channel(
            "/input",
            "fulcrum.OperatorCommand",
            &json!({"type": "object", "title": "fulcrum.OperatorCommand",
                "description": "an operator command as it arrived (before the runtime's checks): twist [v; w] in m/s and rad/s in `frame`; null for a non-finite value (refused by the checks); replayed by [input] source = \"recorded\" with this log as its file",
                "properties": {
                "t": {"type": "number"}, "tick": {"type": "integer"},
                "linear": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
                "angular": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
                "frame": {"type": "string"}, "clutch": {"type": "boolean"}, "deadman": {"type": "boolean"}}}),
        )?;
        Ok(Ids {
            commanded,
            measured: measured_id,
            gripper,
            gripper_measured,
            suture,
            suture_measured,
            outputs,
            solver,
            state,
            faults,
            events,
            input,
            levels,
        })
    }

    /// The `fulcrum.run` metadata record, indexed in the summary.
    fn write_metadata(&mut self) -> Result<(), String> {
        let l = &self.layout;
        let meta: BTreeMap<String, String> = [
            ("scene", l.scene.clone()),
            ("joints", l.joints.join(",")),
            ("joint_units", l.joint_units.join(",")),
            ("units", "SI: m, rad, s".to_string()),
            ("measured", l.measured.to_string()),
            ("ticks", l.ticks.to_string()),
            ("dt", l.dt.to_string()),
            ("outputs", l.outputs.join(",")),
        ]
        .into_iter()
        .chain(l.suture.iter().flat_map(|s| {
            [
                ("suture_task", s.task.clone()),
                ("suture_frame", s.frame.clone()),
                (
                    "suture_topic",
                    if s.own_channels {
                        "/suture"
                    } else {
                        "/gripper"
                    }
                    .to_string(),
                ),
            ]
        }))
        .map(|(k, v)| (k.to_string(), v))
        .chain(l.setup.iter().map(|(k, v)| (k.clone(), v.clone())))
        .collect();
        let mut buf = Vec::new();
        format::metadata(&mut buf, "fulcrum.run", &meta);
        self.metadata.push(MetadataIndex {
            offset: self.out.pos,
            length: buf.len() as u64,
            name: "fulcrum.run".into(),
        });
        self.out.put(&buf).map_err(err)
    }

    fn put(&mut self, channel: u16, t: f64, v: &Value) -> Result<(), String> {
        self.json.clear();
        serde_json::to_writer(&mut self.json, v).map_err(err)?;
        self.seq = self.seq.wrapping_add(1);
        let time = ns(t);
        let head = format::message_head(channel, self.seq, time, time, self.json.len());
        self.out.put(&head).map_err(err)?;
        self.out.put(&self.json).map_err(err)?;
        // Channel ids are 1, 2, ...: the counter of channel `id` is at `id - 1`.
        self.stats
            .count(usize::from(channel.saturating_sub(1)), time);
        Ok(())
    }

    fn flush(&mut self) -> Result<(), String> {
        self.out.w.flush().map_err(err)
    }

    /// Logs one tick on every tick channel; hands the log to the OS every [`FLUSH_EVERY`]
    /// ticks.
    pub fn tick(&mut self, k: &TickLog<'_>) -> Result<(), String> {
        let norm = |d: &[f64; 3]| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let v = json!({"t": k.t, "tick": k.tick, "name": self.layout.joints,
            "position": k.commanded, "velocity": k.rates});
        self.put(self.ids.commanded, k.t, &v)?;
        if let (Some(ch), Some(m)) = (self.ids.measured, k.measured) {
            let v = json!({"t": k.t, "tick": k.tick, "name": self.layout.joints, "position": m});
            self.put(ch, k.t, &v)?;
        }
        let v = json!({"t": k.t, "position": k.gripper, "drift": k.drift, "drift_norm": norm(&k.drift),
            "rotation": k.rotation});
        self.put(self.ids.gripper, k.t, &v)?;
        if let (Some(ch), Some((p, d))) = (self.ids.gripper_measured, k.gripper_measured) {
            let v = json!({"t": k.t, "position": p, "drift": d, "drift_norm": norm(&d),
                "rotation": k.rotation_measured.unwrap_or([f64::NAN; 9])});
            self.put(ch, k.t, &v)?;
        }
        let pose = |p: &PoseLog| {
            json!({"t": k.t, "position": p.position, "drift": p.drift, "drift_norm": norm(&p.drift),
                "rotation": p.rotation})
        };
        if let (Some(ch), Some(p)) = (self.ids.suture, &k.suture) {
            self.put(ch, k.t, &pose(p))?;
        }
        if let (Some(ch), Some(p)) = (self.ids.suture_measured, &k.suture_measured) {
            self.put(ch, k.t, &pose(p))?;
        }
        let mut o = Map::new();
        o.insert("t".into(), json!(k.t));
        for (name, x) in self.layout.outputs.iter().zip(k.outputs) {
            o.insert(name.clone(), json!(x));
        }
        self.put(self.ids.outputs, k.t, &Value::Object(o))?;
        let mut active = Map::new();
        for (name, a) in self.layout.active_tasks.iter().zip(k.task_active) {
            active.insert(name.clone(), json!(a));
        }
        let v = json!({"t": k.t, "tick": k.tick, "status": k.status,
            "active_rows": k.active_rows, "active": active, "solve_us": k.solve_us,
            "levels_reached": k.levels_reached, "level_residuals": k.level_residuals});
        self.put(self.ids.solver, k.t, &v)?;
        self.ticks += 1;
        if self.ticks.is_multiple_of(FLUSH_EVERY) {
            self.flush()?;
        }
        Ok(())
    }

    /// Logs each priority level at the run's end (`levels`: summary.json's
    /// `levels_at_end`).
    pub fn levels(&mut self, t: f64, levels: &Value) -> Result<(), String> {
        let v = json!({"t": t, "levels": levels});
        self.put(self.ids.levels, t, &v)
    }

    /// Logs the operating state when it changed.
    pub fn state(&mut self, t: f64, state: &str, reason: &str) -> Result<(), String> {
        if self.last_state.as_deref() == Some(state) {
            return Ok(());
        }
        self.last_state = Some(state.to_string());
        let v = json!({"t": t, "state": state, "reason": reason});
        self.put(self.ids.state, t, &v)
    }

    /// Logs a fault (and hands the log to the OS: the fault is on disk at once).
    pub fn fault(&mut self, t: f64, message: &str) -> Result<(), String> {
        self.state(t, "FAULT", message)?;
        let v = json!({"t": t, "message": message});
        self.put(self.ids.faults, t, &v)?;
        self.flush()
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
        self.put(self.ids.events, t, &v)?;
        self.flush()
    }

    /// Logs an operator command as it arrived at tick `tick` (non-finite values as null),
    /// naming its tool in a scene whose input drives several.
    pub fn input(&mut self, t: f64, tick: u64, c: &Command<'_>) -> Result<(), String> {
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let w = c.twist;
        let mut v = json!({"t": t, "tick": tick,
            "linear": [num(w[0]), num(w[1]), num(w[2])],
            "angular": [num(w[3]), num(w[4]), num(w[5])],
            "frame": c.frame, "clutch": c.clutch, "deadman": c.deadman});
        if let Some(tool) = c.tool {
            v["tool"] = json!(tool);
        }
        self.put(self.ids.input, t, &v)
    }

    /// Ends the file: DataEnd, the summary section (schemas, channels, statistics,
    /// metadata index), the summary offsets, the footer and the closing magic. Once: a
    /// second call does nothing.
    pub fn finish(&mut self) -> Result<(), String> {
        if self.finished {
            return Ok(());
        }
        self.finished = true;
        let summary = Summary {
            schemas: &self.schemas,
            channels: &self.channels,
            stats: &self.stats,
            metadata: &self.metadata,
        };
        format::write_end(&mut self.out, &summary).map_err(err)
    }
}

impl Drop for RunLog {
    /// A log dropped unfinished (a run that ended through an error or a panic) is still
    /// ended as a complete file.
    fn drop(&mut self) {
        let _ = self.finish();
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

/// A damaged region of a log: bytes where a record should start and none does, up to the
/// next plausible record.
#[derive(Clone, Debug, PartialEq)]
pub struct Damage {
    /// Where it starts: a byte offset from the start of the file.
    pub offset: u64,
    /// The bytes skipped, to the next plausible record (or to the end of the file).
    pub skipped: u64,
    /// What was found at `offset`.
    pub problem: Problem,
    /// Messages read before it.
    pub messages_before: usize,
    /// Messages read after it, to the end of the file.
    pub messages_after: usize,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "damaged at byte {} ({}), {} bytes skipped, {} messages read after it",
            grouped(self.offset),
            self.problem,
            grouped(self.skipped),
            grouped(self.messages_after as u64)
        )
    }
}

/// `n` with thousands separators: 9,123.
pub fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// What [`read`] found.
#[derive(Clone, Debug, Default)]
pub struct ReadBack {
    /// Every whole message, in file order (around damaged regions, if any).
    pub messages: Vec<Logged>,
    /// Whether the file ends before its footer (a run killed, or still writing): the
    /// messages are those before the cut.
    pub truncated: bool,
    /// The run's metadata (`scene`, `joints`, `units`).
    pub metadata: BTreeMap<String, String>,
    /// Each damaged region, in file order; empty for a complete log and for a killed
    /// run's (whose cut tail is [`ReadBack::tail_bytes`], not damage).
    pub damage: Vec<Damage>,
    /// The bytes after the last whole record of a truncated log (its cut record); 0 for a
    /// complete one.
    pub tail_bytes: u64,
    /// A data section whose bytes do not match the CRC its DataEnd record holds: (stored,
    /// computed). With no damaged region, a byte changed inside a record.
    pub crc_mismatch: Option<(u32, u32)>,
}

/// Reads a run log: a complete one, a killed run's (up to its last whole record), a
/// damaged one (around its damage). Refuses what is not an MCAP log, saying what it is.
pub fn read(path: &Path) -> Result<ReadBack, String> {
    let bytes = load::load(path)?;
    read_bytes(&bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// [`read`] of a file's bytes.
fn read_bytes(bytes: &[u8]) -> Result<ReadBack, String> {
    load::check_magic(bytes)?;
    let s = scan::Scan::run(bytes, true);
    Ok(ReadBack {
        messages: s.messages,
        truncated: !s.complete,
        metadata: s.metadata,
        damage: s.damage,
        tail_bytes: s.tail as u64,
        crc_mismatch: s.crc_mismatch,
    })
}
