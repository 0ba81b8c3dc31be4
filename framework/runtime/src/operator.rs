//! The operator in the loop: the input source polled once per optimizer tick and its
//! commands checked before any task sees them (reliability rows 6, 11, 24):
//!
//! - a command with a NaN or infinite value, or a speed beyond its bound (the scene's
//!   `[input] max_speed` / `max_angular_speed`, by default the physical bounds of a speed,
//!   100 m/s and 1000 rad/s: a finite 1e308 used to reach the QP and overflow there), is
//!   refused (counted) and the teleop task holds until a valid one arrives;
//! - nothing fresh for longer than the time-out (or nothing yet) is silence: hold;
//! - the deadman released or the clutch open: hold;
//! - otherwise the latest command is in force (zero-order hold between arrivals).
//!
//! Holding means the teleop task asks for zero twist; the other tasks and every
//! constraint go on as before. Nothing here blocks or allocates per tick.
//!
//! A scene of several tools (`[input] tools = ["left", "right"]`) has one stream per tool
//! from its one source ([`InputSource::poll_tool`]: the keyboard's Tab, the Zenoh topics
//! per tool, a recording's `tool` column), each checked on its own: a NaN for one tool
//! holds that tool, not the other.

use fulcrum_core::{InputSource, InputState, OperatorCommand, OperatorInput};

use crate::servo::Fault;

/// Ticks per input state over a run, and commands received.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InputCounts {
    /// Commands received (valid or not).
    pub commands: u64,
    /// Of those, refused for a NaN or infinite value or a speed beyond its bound.
    pub refused: u64,
    /// Ticks with a command in force.
    pub active_ticks: u64,
    /// Ticks held because the clutch was open.
    pub clutched_ticks: u64,
    /// Ticks held because the deadman was released.
    pub released_ticks: u64,
    /// Ticks held for silence (nothing fresh within the time-out).
    pub silent_ticks: u64,
    /// Ticks held after a refused command.
    pub refused_ticks: u64,
}

/// The largest speeds a command may ask for, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandBounds {
    /// |v|, m/s.
    pub linear: f64,
    /// |ω|, rad/s.
    pub angular: f64,
}

impl Default for CommandBounds {
    /// The physical bounds of a linear and an angular speed.
    fn default() -> Self {
        CommandBounds {
            linear: fulcrum_core::Dimension::LINEAR_SPEED.physical_limit(),
            angular: fulcrum_core::Dimension::ANGULAR_SPEED.physical_limit(),
        }
    }
}

impl CommandBounds {
    /// Whether `c` is a command to act on: every value finite, both speeds within bounds.
    pub fn admit(&self, c: &OperatorCommand) -> bool {
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        c.twist.iter().all(|x| x.is_finite())
            && norm(&c.twist[..3]) <= self.linear
            && norm(&c.twist[3..]) <= self.angular
    }
}

/// One tool's stream, as the checks left it.
#[derive(Clone, Copy, Debug)]
struct Stream {
    last: Option<OperatorCommand>,
    last_fresh_t: f64,
    /// The latest arrival was refused, at this time.
    refused_at: Option<f64>,
    /// The command that arrived at the last `at`, as it arrived (for the log: a replay
    /// of the log is this sequence).
    arrived: Option<OperatorCommand>,
    /// What the tasks of this tool see.
    input: OperatorInput,
    counts: InputCounts,
}

impl Stream {
    fn new() -> Self {
        Stream {
            last: None,
            last_fresh_t: f64::NEG_INFINITY,
            refused_at: None,
            arrived: None,
            input: OperatorInput::silent(),
            counts: InputCounts::default(),
        }
    }

    /// Takes what arrived at `t` through the checks.
    fn take(
        &mut self,
        polled: Option<OperatorCommand>,
        t: f64,
        bounds: &CommandBounds,
        timeout: f64,
    ) {
        self.arrived = polled;
        if let Some(c) = polled {
            self.counts.commands += 1;
            if bounds.admit(&c) {
                self.last = Some(c);
                self.last_fresh_t = t;
                self.refused_at = None;
            } else {
                self.counts.refused += 1;
                self.refused_at = Some(t);
            }
        }
        let age = t - self.last_fresh_t;
        let state = match (self.refused_at, &self.last) {
            (Some(r), _) if t - r <= timeout => InputState::Refused,
            (_, None) => InputState::Silent,
            _ if age > timeout => InputState::Silent,
            (_, Some(c)) if !c.deadman => InputState::Released,
            (_, Some(c)) if c.clutch => InputState::Clutched,
            _ => InputState::Active,
        };
        let counter = match state {
            InputState::Active => &mut self.counts.active_ticks,
            InputState::Clutched => &mut self.counts.clutched_ticks,
            InputState::Released => &mut self.counts.released_ticks,
            InputState::Silent => &mut self.counts.silent_ticks,
            InputState::Refused => &mut self.counts.refused_ticks,
        };
        *counter += 1;
        let mut command = self.last.unwrap_or(OperatorCommand::world([0.0; 6]));
        if state != InputState::Active {
            command.twist = [0.0; 6];
        }
        self.input = OperatorInput {
            state,
            command,
            age: if age.is_finite() { age } else { f64::INFINITY },
        };
    }
}

/// Most tools one input source drives (the scene's bound, [`fulcrum_core::MAX_INPUT_TOOLS`]).
pub const MAX_TOOLS: usize = fulcrum_core::MAX_INPUT_TOOLS;

/// An input source with its checks, one stream per tool it drives.
pub struct Operator {
    source: Box<dyn InputSource>,
    timeout: f64,
    bounds: CommandBounds,
    streams: Vec<Stream>,
}

impl Operator {
    /// Checks `source`'s commands with a silence time-out of `timeout` s.
    pub fn new(source: Box<dyn InputSource>, timeout: f64) -> Self {
        Operator {
            source,
            timeout,
            bounds: CommandBounds::default(),
            streams: vec![Stream::new()],
        }
    }

    /// With these bounds on a command's speeds instead of the physical ones.
    pub fn with_bounds(mut self, bounds: CommandBounds) -> Self {
        self.bounds = bounds;
        self
    }

    /// Driving `n` tools (1 to [`MAX_TOOLS`]), each its own stream.
    pub fn with_tools(mut self, n: usize) -> Self {
        self.streams = vec![Stream::new(); n.clamp(1, MAX_TOOLS)];
        self
    }

    /// The tools it drives.
    pub fn tools(&self) -> usize {
        self.streams.len()
    }

    /// The command that arrived for tool `k` at the last [`Operator::at`], before the
    /// checks.
    pub fn arrived_of(&self, k: usize) -> Option<OperatorCommand> {
        self.streams.get(k).and_then(|s| s.arrived)
    }

    /// What tool `k`'s tasks see after the last [`Operator::at`].
    pub fn input_of(&self, k: usize) -> OperatorInput {
        self.streams
            .get(k)
            .map_or(OperatorInput::silent(), |s| s.input)
    }

    /// Tool `k`'s counts.
    pub fn counts_of(&self, k: usize) -> InputCounts {
        self.streams
            .get(k)
            .map_or_else(InputCounts::default, |s| s.counts)
    }

    /// The source's name.
    pub fn name(&self) -> &str {
        self.source.name()
    }

    /// Polls the source at run time `t`, every tool's stream, and returns what the first
    /// tool's tasks see ([`Operator::input_of`] for the others). A failing source is a
    /// fault of the run.
    pub fn at(&mut self, t: f64) -> Result<OperatorInput, Fault> {
        for k in 0..self.streams.len() {
            let polled = self.source.poll_tool(t, k).map_err(|e| Fault {
                t,
                message: format!("input source `{}` failed: {e}", self.source.name()),
            })?;
            self.streams[k].take(polled, t, &self.bounds, self.timeout);
        }
        Ok(self.streams[0].input)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fulcrum_core::ModelError;

    /// Hands out a fixed script: (time from which it is fresh, command).
    struct Script(Vec<(f64, OperatorCommand)>, usize);

    impl InputSource for Script {
        fn name(&self) -> &str {
            "script"
        }
        fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
            let mut out = None;
            while self.1 < self.0.len() && self.0[self.1].0 <= t {
                out = Some(self.0[self.1].1);
                self.1 += 1;
            }
            Ok(out)
        }
    }

    #[test]
    fn nan_is_refused_silence_holds_clutch_and_deadman_hold_and_a_valid_command_resumes() {
        let v = OperatorCommand::world([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let nan = OperatorCommand::world([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let clutched = OperatorCommand { clutch: true, ..v };
        let released = OperatorCommand {
            deadman: false,
            ..v
        };
        let script = vec![
            (0.0, v),
            (0.045, nan),
            (0.095, v),
            (0.395, clutched),
            (0.495, released),
            (0.595, v),
        ];
        let mut op = Operator::new(Box::new(Script(script, 0)), 0.1);
        let states: Vec<(f64, InputState, f64)> = (0..70)
            .map(|k| {
                let t = k as f64 * 0.01;
                let i = op.at(t).unwrap();
                (t, i.state, i.command.twist[0])
            })
            .collect();
        let at = |t: f64| states[(t / 0.01).round() as usize];
        assert_eq!(at(0.0).1, InputState::Active);
        assert_eq!(at(0.0).2, 0.01);
        // The NaN command is refused, and nothing moves until the next valid one.
        assert_eq!(at(0.05).1, InputState::Refused);
        assert_eq!(at(0.05).2, 0.0);
        assert_eq!(at(0.09).1, InputState::Refused);
        assert_eq!(at(0.10).1, InputState::Active);
        // Held by zero-order hold within the time-out, silent past it.
        assert_eq!(at(0.19).1, InputState::Active);
        assert_eq!(at(0.22).1, InputState::Silent);
        assert_eq!(at(0.22).2, 0.0);
        assert_eq!(at(0.40).1, InputState::Clutched);
        assert_eq!(at(0.40).2, 0.0);
        assert_eq!(at(0.50).1, InputState::Released);
        assert_eq!(at(0.60).1, InputState::Active);
        assert_eq!(op.counts_of(0).commands, 6);
        assert_eq!(op.counts_of(0).refused, 1);
        assert_eq!(op.counts_of(0).refused_ticks, 5);
        let total = op.counts_of(0).active_ticks
            + op.counts_of(0).clutched_ticks
            + op.counts_of(0).released_ticks
            + op.counts_of(0).silent_ticks
            + op.counts_of(0).refused_ticks;
        assert_eq!(total, 70);
    }
}
