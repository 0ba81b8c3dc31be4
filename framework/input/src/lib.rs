//! Operator input sources ([`fulcrum_core::InputSource`]): where the commands of the
//! person (or program) in the loop come from. [`Recorded`] replays a CSV of twists on the
//! run's clock, or the commands a previous run received (its run.mcap `/input`, a
//! keyboard or a console session among them): deterministic in lockstep, the source the
//! tests and the soak use.
//!
//! The CSV: a header line, then one command per line, `t,vx,vy,vz,wx,wy,wz[,clutch]`,
//! t in s from the start of the run (increasing), the twist in m/s and rad/s in the
//! scene's `[input] frame`, clutch 0 (closed) or 1 (open: hold). A command is fresh at
//! the first tick at or after its t and stays in force (zero-order hold) until the next
//! one or the input's time-out; a gap longer than the time-out is a silence, and the end
//! of the file is one too. `nan` or `inf` values parse, and the runtime refuses them (the
//! way to record a faulty master).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crossbeam_utils::atomic::AtomicCell;
use fulcrum_core::{CommandFrame, InputSource, ModelError, OperatorCommand};

/// The latest command of a source fed by its own thread (a keyboard, a network
/// subscriber), with a sequence number that its writer increments at each store.
pub type LatestCell = Arc<AtomicCell<(u64, OperatorCommand)>>;

/// A new cell, holding "nothing yet" (sequence 0).
pub fn latest_cell() -> LatestCell {
    Arc::new(AtomicCell::new((0, OperatorCommand::world([0.0; 6]))))
}

/// A source fed through a [`LatestCell`] per tool: a poll only reads its tool's cell
/// (never blocks) and hands out a command once, when its sequence number is new.
pub struct LatestSource {
    name: &'static str,
    /// Per tool: the cell and the sequence number last handed out.
    cells: Vec<(LatestCell, u64)>,
}

impl LatestSource {
    /// The source `name` reading `cell` (one tool).
    pub fn new(name: &'static str, cell: LatestCell) -> Self {
        Self::tools(name, vec![cell])
    }

    /// The source `name` of several tools, one cell each, in the order of the scene's
    /// `[input] tools`.
    pub fn tools(name: &'static str, cells: Vec<LatestCell>) -> Self {
        LatestSource {
            name,
            cells: cells.into_iter().map(|c| (c, 0)).collect(),
        }
    }
}

impl InputSource for LatestSource {
    fn name(&self) -> &str {
        self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        self.poll_tool(t, 0)
    }
    fn poll_tool(&mut self, _t: f64, tool: usize) -> Result<Option<OperatorCommand>, ModelError> {
        let Some((cell, last)) = self.cells.get_mut(tool) else {
            return Ok(None);
        };
        let (seq, cmd) = cell.load();
        if seq == *last {
            return Ok(None);
        }
        *last = seq;
        Ok(Some(cmd))
    }
}

/// A recorded stream of operator commands: one per tool (a `tool` column names it, for a
/// scene whose `[input]` drives several), the first for a recording without one.
#[derive(Clone, Debug)]
pub struct Recorded {
    name: String,
    /// Per tool: the commands and the next one due.
    streams: Vec<(Vec<(f64, OperatorCommand)>, usize)>,
}

/// A CSV that is not a recording, with where.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong, and what would be right.
    pub message: String,
}

impl std::fmt::Display for RecordingError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.path.display(), self.message)
        } else {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.message)
        }
    }
}

impl std::error::Error for RecordingError {}

/// The columns a recording has, in order (`clutch` optional, then `tool` optional: the
/// name of the tool of the scene's `[input] tools` the row is for).
pub const COLUMNS: [&str; 9] = ["t", "vx", "vy", "vz", "wx", "wy", "wz", "clutch", "tool"];

/// The latest time a recording may hold, s (the physical bound of a time).
const MAX_TIME: f64 = fulcrum_types::Dimension::TIME.physical_limit();
/// The physical bounds of the twist columns, SI (m/s, then rad/s).
const SPEED_LIMITS: [f64; 6] = {
    let v = fulcrum_types::Dimension::LINEAR_SPEED.physical_limit();
    let w = fulcrum_types::Dimension::ANGULAR_SPEED.physical_limit();
    [v, v, v, w, w, w]
};

/// A recording's error at a line (1-based; 0: the whole file), as `err` makes it.
type ErrorAt<'a> = dyn Fn(usize, String) -> RecordingError + 'a;

/// A recording's header (its first line): the columns of [`COLUMNS`] up to `wz`, `clutch`
/// or `tool`; a `tool` column only for an input that names its `tools`.
fn header_of<'t>(
    first: Option<&'t str>,
    tools: &[String],
    err: &ErrorAt,
) -> Result<Vec<&'t str>, RecordingError> {
    let header: Vec<&str> = match first {
        Some(h) => h.split(',').map(str::trim).collect(),
        None => return Err(err(0, "empty file; expected a header line".into())),
    };
    if header.len() < 7 || header.len() > 9 || header[..] != COLUMNS[..header.len()] {
        return Err(err(
            1,
            format!(
                "header `{}`; expected `t,vx,vy,vz,wx,wy,wz`, `t,vx,vy,vz,wx,wy,wz,clutch` or `t,vx,vy,vz,wx,wy,wz,clutch,tool` (SI: s, m/s, rad/s)",
                header.join(",")
            ),
        ));
    }
    if header.len() == 9 && tools.is_empty() {
        return Err(err(
            1,
            "the recording has a `tool` column, but the scene's [input] names no `tools`".into(),
        ));
    }
    Ok(header)
}

/// The index in `tools` of the tool a row's `tool` column names.
fn tool_of(
    name: &str,
    tools: &[String],
    line_no: usize,
    err: &ErrorAt,
) -> Result<usize, RecordingError> {
    tools.iter().position(|t| t == name).ok_or_else(|| {
        err(
            line_no,
            format!(
                "tool `{name}` is not one of [input] tools: {}",
                tools.join(", ")
            ),
        )
    })
}

/// A row's numbers: t, the twist and the clutch where given (0 where not).
fn numbers_of(cells: &[&str], line_no: usize, err: &ErrorAt) -> Result<[f64; 8], RecordingError> {
    let mut v = [0.0f64; 8];
    for (k, c) in cells.iter().take(8).enumerate() {
        v[k] = c.parse::<f64>().map_err(|_| {
            err(
                line_no,
                format!("`{c}` in column `{}` is not a number", COLUMNS[k]),
            )
        })?;
    }
    Ok(v)
}

fn check_speeds(v: &[f64; 8], line_no: usize, err: &ErrorAt) -> Result<(), RecordingError> {
    // NaN stays (a dropout the runtime refuses per command: the recordings that
    // test that path hold it); a finite value beyond any physical speed is a
    // mistake of the file.
    for (k, (x, limit)) in v[1..7].iter().zip(SPEED_LIMITS).enumerate() {
        if x.is_finite() && x.abs() > limit {
            return Err(err(
                line_no,
                format!(
                    "{} = {x:e} is beyond any physical speed (|{}| ≤ {limit:e} {})",
                    COLUMNS[k + 1],
                    COLUMNS[k + 1],
                    if k < 3 { "m/s" } else { "rad/s" }
                ),
            ));
        }
    }
    Ok(())
}

/// A row's `clutch`: 0 (closed) or 1 (open).
fn clutch_of(x: f64, line_no: usize, err: &ErrorAt) -> Result<bool, RecordingError> {
    match x {
        0.0 => Ok(false),
        1.0 => Ok(true),
        x => Err(err(
            line_no,
            format!("clutch = {x}: 0 (closed) or 1 (open)"),
        )),
    }
}

impl Recorded {
    /// Reads `path`; the commands are in `frame`.
    pub fn open(path: &Path, frame: CommandFrame) -> Result<Self, RecordingError> {
        Self::open_for(path, frame, &[])
    }

    /// As [`Recorded::open`], for a scene whose input drives `tools` (a `tool` column
    /// names each row's; empty: one stream).
    pub fn open_for(
        path: &Path,
        frame: CommandFrame,
        tools: &[String],
    ) -> Result<Self, RecordingError> {
        let limit = fulcrum_types::file::RECORDING_LIMIT;
        let text = fulcrum_types::file::read_text(path, limit, "recording").map_err(|e| {
            RecordingError {
                path: path.to_path_buf(),
                line: e.at.map_or(0, |(line, _)| line),
                message: e.message,
            }
        })?;
        Self::parse_for(path, &text, frame, tools)
    }

    /// Parses the text of a recording (`path` names it in errors).
    pub fn parse(path: &Path, text: &str, frame: CommandFrame) -> Result<Self, RecordingError> {
        Self::parse_for(path, text, frame, &[])
    }

    /// As [`Recorded::parse`], for an input that drives `tools`.
    pub fn parse_for(
        path: &Path,
        text: &str,
        frame: CommandFrame,
        tools: &[String],
    ) -> Result<Self, RecordingError> {
        let err = |line: usize, message: String| RecordingError {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text.lines().enumerate();
        let header = header_of(lines.next().map(|(_, h)| h), tools, &err)?;
        let tool_column = header.len() == 9;
        let mut streams: Vec<(Vec<(f64, OperatorCommand)>, usize)> =
            vec![(Vec::new(), 0); tools.len().max(1)];
        for (i, line) in lines {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != header.len() {
                return Err(err(
                    line_no,
                    format!("{} values, the header has {}", cells.len(), header.len()),
                ));
            }
            let tool = if tool_column {
                tool_of(cells[8], tools, line_no, &err)?
            } else {
                0
            };
            let rows = &mut streams[tool].0;
            let v = numbers_of(&cells, line_no, &err)?;
            let t = v[0];
            if !(0.0..=MAX_TIME).contains(&t) || rows.last().is_some_and(|(t0, _)| t <= *t0) {
                return Err(err(
                    line_no,
                    format!(
                        "t = {t} s: times must be increasing, from 0 s (the run's start) to \
                         {MAX_TIME:e} s"
                    ),
                ));
            }
            check_speeds(&v, line_no, &err)?;
            let clutch = if header.len() >= 8 {
                clutch_of(v[7], line_no, &err)?
            } else {
                false
            };
            rows.push((
                t,
                OperatorCommand {
                    twist: [v[1], v[2], v[3], v[4], v[5], v[6]],
                    frame,
                    clutch,
                    deadman: true,
                },
            ));
        }
        if streams.iter().all(|(rows, _)| rows.is_empty()) {
            return Err(err(0, "no commands after the header".into()));
        }
        Ok(Recorded {
            name: format!(
                "recorded {}",
                path.file_name().map_or_else(
                    || path.display().to_string(),
                    |f| f.to_string_lossy().into_owned()
                )
            ),
            streams,
        })
    }

    /// Reads the commands a previous run received from its log (run.mcap, channel
    /// `/input`): each command is fresh at the tick at which it arrived there, on this
    /// run's clock (tick × `dt`), with its own frame, clutch and deadman; a value the log
    /// holds as null (a NaN or Inf that arrived) is NaN again, refused again by the checks.
    /// Replaying a lockstep run's log in lockstep gives its input tick for tick; a real-time
    /// session's log gives the commands at the ticks they arrived (the silence time-out is
    /// judged again on the replay's clock).
    pub fn open_log(path: &Path, dt: f64) -> Result<Self, RecordingError> {
        Self::open_log_for(path, dt, &[])
    }

    /// As [`Recorded::open_log`], for an input that drives `tools`: each `/input` message
    /// names its tool (`tool`; the first without one).
    pub fn open_log_for(path: &Path, dt: f64, tools: &[String]) -> Result<Self, RecordingError> {
        let err = |message: String| RecordingError {
            path: path.to_path_buf(),
            line: 0,
            message,
        };
        let log = fulcrum_log::read(path).map_err(|e| err(format!("cannot read the log: {e}")))?;
        // A replay is the operator's commands as they arrived, every one: a log with
        // damage in it has lost some, and replaying the rest would be another operator.
        if let Some(d) = log.damage.first() {
            return Err(err(format!(
                "the log is damaged ({} region(s), the first at byte {}): its commands cannot \
                 be replayed whole; `fulcrum report` says where",
                log.damage.len(),
                d.offset
            )));
        }
        if log.crc_mismatch.is_some() {
            return Err(err(
                "the log's data does not match its CRC: its commands cannot be trusted for a replay"
                    .into(),
            ));
        }
        let mut streams: Vec<(Vec<(f64, OperatorCommand)>, usize)> =
            vec![(Vec::new(), 0); tools.len().max(1)];
        let mut last_tick: Vec<Option<u64>> = vec![None; streams.len()];
        for (i, m) in log
            .messages
            .iter()
            .filter(|m| m.topic == "/input")
            .enumerate()
        {
            let v = &m.value;
            let bad = |what: &str| err(format!("/input message {}: {what}: {v}", i + 1));
            let tick = v["tick"].as_u64().ok_or_else(|| bad("no `tick`"))?;
            let tool = match v["tool"].as_str() {
                None => 0,
                Some(name) => tools
                    .iter()
                    .position(|t| t == name)
                    .ok_or_else(|| bad("its `tool` is not one of the scene's [input] tools"))?,
            };
            if last_tick[tool].is_some_and(|l| tick <= l) {
                return Err(bad("ticks must increase"));
            }
            last_tick[tool] = Some(tick);
            let mut twist = [0.0; 6];
            for (k, key) in ["linear", "angular"].iter().enumerate() {
                let a = v[key]
                    .as_array()
                    .filter(|a| a.len() == 3)
                    .ok_or_else(|| bad(&format!("`{key}` is not 3 values")))?;
                for (j, x) in a.iter().enumerate() {
                    twist[3 * k + j] = match x {
                        serde_json::Value::Null => f64::NAN,
                        x => x
                            .as_f64()
                            .ok_or_else(|| bad(&format!("`{key}` is not numbers")))?,
                    };
                }
            }
            let name = v["frame"].as_str().unwrap_or("");
            let frame = *CommandFrame::ALL
                .iter()
                .find(|c| c.name() == name)
                .ok_or_else(|| bad("`frame` is not world, tool or camera"))?;
            let flag = |key: &str| v[key].as_bool().ok_or_else(|| bad(&format!("no `{key}`")));
            streams[tool].0.push((
                tick as f64 * dt,
                OperatorCommand {
                    twist,
                    frame,
                    clutch: flag("clutch")?,
                    deadman: flag("deadman")?,
                },
            ));
        }
        if streams.iter().all(|(rows, _)| rows.is_empty()) {
            return Err(err(
                "the log has no operator commands (`/input`): it is not the log of a run with an [input]".into(),
            ));
        }
        Ok(Recorded {
            name: format!(
                "recorded {} (log)",
                path.file_name().map_or_else(
                    || path.display().to_string(),
                    |f| f.to_string_lossy().into_owned()
                )
            ),
            streams,
        })
    }

    /// The commands of the first tool, with their times.
    pub fn rows(&self) -> &[(f64, OperatorCommand)] {
        &self.streams[0].0
    }
}

impl InputSource for Recorded {
    fn name(&self) -> &str {
        &self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        self.poll_tool(t, 0)
    }
    fn poll_tool(&mut self, t: f64, tool: usize) -> Result<Option<OperatorCommand>, ModelError> {
        let Some((rows, next)) = self.streams.get_mut(tool) else {
            return Ok(None);
        };
        // Every command due by `t`; the latest is the one in force. (At 100 Hz ticks and a
        // faster recording, the ones in between are skipped, as a sampled master's are.)
        let mut fresh = None;
        // A tick's time is k·ΔT in floating point: a command recorded at that instant is
        // due at that tick even when the product lands a few ulps below it.
        let due = t + 1e-9;
        while *next < rows.len() && rows[*next].0 <= due {
            fresh = Some(rows[*next].1);
            *next += 1;
        }
        Ok(fresh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_replays_on_the_clock_and_bad_lines_are_named() {
        let p = Path::new("rec.csv");
        let text = "t,vx,vy,vz,wx,wy,wz,clutch\n0,0.001,0,0,0,0,0,0\n0.05,nan,0,0,0,0,0,0\n0.1,0,0.002,0,0,0,0,1\n";
        let mut r = Recorded::parse(p, text, CommandFrame::Tool).unwrap();
        let first = r.poll(0.0).unwrap().unwrap();
        assert_eq!(first.twist[0], 0.001);
        assert_eq!(first.frame, CommandFrame::Tool);
        assert!(r.poll(0.01).unwrap().is_none(), "nothing new until 0.05 s");
        assert!(r.poll(0.05).unwrap().unwrap().twist[0].is_nan());
        let c = r.poll(0.3).unwrap().unwrap();
        assert!(c.clutch && c.twist[1] == 0.002);
        assert!(
            r.poll(1.0).unwrap().is_none(),
            "the end of the file is silence"
        );

        let e = Recorded::parse(p, "t,vx\n", CommandFrame::World).unwrap_err();
        assert_eq!(e.line, 1);
        assert!(e.to_string().starts_with("rec.csv:1: header"), "{e}");
        let e = Recorded::parse(
            p,
            "t,vx,vy,vz,wx,wy,wz\n0,0,0,0,0,0,0\n0,1,0,0,0,0,0\n",
            CommandFrame::World,
        )
        .unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.message.contains("increasing"), "{e}");
        let e = Recorded::parse(
            p,
            "t,vx,vy,vz,wx,wy,wz\n0,fast,0,0,0,0,0\n",
            CommandFrame::World,
        )
        .unwrap_err();
        assert!(e.to_string().contains("`fast` in column `vx`"), "{e}");
    }
}

/// One source per tool, as one input of several tools: tool k's commands are source k's
/// (the soak's two adversarial operators, each seeded on its own).
pub struct PerTool {
    name: String,
    sources: Vec<Box<dyn InputSource>>,
}

impl PerTool {
    /// The sources, in the order of the scene's `[input] tools`.
    pub fn new(sources: Vec<Box<dyn InputSource>>) -> Self {
        let name = sources
            .iter()
            .map(|s| s.name())
            .collect::<Vec<_>>()
            .join(" + ");
        PerTool { name, sources }
    }
}

impl InputSource for PerTool {
    fn name(&self) -> &str {
        &self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        self.poll_tool(t, 0)
    }
    fn poll_tool(&mut self, t: f64, tool: usize) -> Result<Option<OperatorCommand>, ModelError> {
        match self.sources.get_mut(tool) {
            Some(s) => s.poll(t),
            None => Ok(None),
        }
    }
}

/// A seeded adversarial operator (the soak's, docs/teleop.md): phases of random length,
/// each one of
///
/// - a **burst**: a random direction at up to `burst` times the nominal speeds;
/// - **reversals**: the same, its sign flipped every 50 ms;
/// - a long **push** (2-10 s) in one direction at the nominal speeds, into whatever
///   limit or fixture lies that way;
/// - a **silence** (50 ms - 1 s without a command);
/// - a **NaN burst** (20-200 ms of NaN or infinite values);
/// - the **clutch** open for 0.1-1 s;
///
/// commands at `rate` Hz on the run's clock. The same seed gives the same session.
#[derive(Clone, Debug)]
pub struct Adversarial {
    name: String,
    rng: u64,
    rate: f64,
    linear: f64,
    angular: f64,
    burst: f64,
    frame: CommandFrame,
    /// The current phase: its kind, end time, and twist.
    phase: (Phase, f64, [f64; 6]),
    next_t: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Burst,
    Reversals,
    Push,
    Silence,
    NanBurst,
    Clutch,
}

/// The settings of an [`Adversarial`] source.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdversarialSpec {
    /// Seed of the session.
    pub seed: u64,
    /// Commands per second.
    pub rate: f64,
    /// Nominal linear speed, m/s.
    pub linear: f64,
    /// Nominal angular speed, rad/s.
    pub angular: f64,
    /// A burst's factor on the nominal speeds.
    pub burst: f64,
    /// Frame of the commands.
    pub frame: CommandFrame,
}

impl Adversarial {
    /// A session.
    pub fn new(spec: AdversarialSpec) -> Self {
        let mut a = Adversarial {
            name: format!("adversarial seed {}", spec.seed),
            // xorshift64* must not start at 0.
            rng: spec.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            rate: spec.rate,
            linear: spec.linear,
            angular: spec.angular,
            burst: spec.burst,
            frame: spec.frame,
            phase: (Phase::Silence, 0.0, [0.0; 6]),
            next_t: 0.0,
        };
        a.new_phase(0.0);
        a
    }

    fn unit(&mut self) -> f64 {
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// A random direction in 3D, scaled.
    fn direction(&mut self, scale: f64) -> [f64; 3] {
        loop {
            let v = [
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            ];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if n > 0.1 && n <= 1.0 {
                return [v[0] / n * scale, v[1] / n * scale, v[2] / n * scale];
            }
        }
    }

    fn new_phase(&mut self, t: f64) {
        let kind = match (self.unit() * 6.0) as u32 {
            0 => Phase::Burst,
            1 => Phase::Reversals,
            2 => Phase::Push,
            3 => Phase::Silence,
            4 => Phase::NanBurst,
            _ => Phase::Clutch,
        };
        let (length, speed) = match kind {
            Phase::Burst => (self.range(0.1, 1.0), self.range(1.0, self.burst)),
            Phase::Reversals => (self.range(0.3, 2.0), self.range(1.0, self.burst)),
            Phase::Push => (self.range(2.0, 10.0), 1.0),
            Phase::Silence => (self.range(0.05, 1.0), 0.0),
            Phase::NanBurst => (self.range(0.02, 0.2), 0.0),
            Phase::Clutch => (self.range(0.1, 1.0), 1.0),
        };
        let v = self.direction(self.linear * speed);
        let w = self.direction(self.angular * speed);
        self.phase = (kind, t + length, [v[0], v[1], v[2], w[0], w[1], w[2]]);
    }
}

impl InputSource for Adversarial {
    fn name(&self) -> &str {
        &self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        if t >= self.phase.1 {
            self.new_phase(t);
        }
        if t + 1e-9 < self.next_t {
            return Ok(None);
        }
        self.next_t = t + 1.0 / self.rate;
        let (kind, _, mut twist) = self.phase;
        let mut clutch = false;
        match kind {
            Phase::Silence => return Ok(None),
            Phase::NanBurst => {
                let bad = if self.unit() < 0.5 {
                    f64::NAN
                } else {
                    f64::INFINITY
                };
                let i = (self.unit() * 6.0) as usize;
                twist[i.min(5)] = bad;
            }
            Phase::Reversals => {
                if ((t * 20.0).floor() as i64) % 2 == 1 {
                    twist = twist.map(|x| -x);
                }
            }
            Phase::Clutch => clutch = true,
            Phase::Burst | Phase::Push => {}
        }
        Ok(Some(OperatorCommand {
            twist,
            frame: self.frame,
            clutch,
            deadman: true,
        }))
    }
}

#[cfg(test)]
mod adversarial_tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_session_and_every_phase_occurs() {
        let spec = AdversarialSpec {
            seed: 7,
            rate: 100.0,
            linear: 0.002,
            angular: 0.1,
            burst: 10.0,
            frame: CommandFrame::World,
        };
        let (mut a, mut b) = (Adversarial::new(spec), Adversarial::new(spec));
        let (mut nan, mut silent, mut clutch, mut fast) = (0, 0, 0, 0);
        for k in 0..100_000 {
            let t = k as f64 * 0.01;
            let (x, y) = (a.poll(t).unwrap(), b.poll(t).unwrap());
            assert_eq!(format!("{x:?}"), format!("{y:?}"), "tick {k}");
            match x {
                None => silent += 1,
                Some(c) if c.twist.iter().any(|v| !v.is_finite()) => nan += 1,
                Some(c) if c.clutch => clutch += 1,
                Some(c) => {
                    let v = (c.twist[0].powi(2) + c.twist[1].powi(2) + c.twist[2].powi(2)).sqrt();
                    if v > 5.0 * 0.002 {
                        fast += 1;
                    }
                }
            }
        }
        assert!(
            nan > 100 && silent > 1000 && clutch > 1000 && fast > 1000,
            "nan {nan}, silent {silent}, clutch {clutch}, fast {fast}"
        );
    }
}
