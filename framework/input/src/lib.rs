//! Operator input sources ([`fulcrum_core::InputSource`]): where the commands of the
//! person (or program) in the loop come from. [`Recorded`] replays a CSV of twists on the
//! run's clock: deterministic in lockstep, the source the tests and the soak use.
//!
//! The CSV: a header line, then one command per line, `t,vx,vy,vz,wx,wy,wz[,clutch]`,
//! t in s from the start of the run (increasing), the twist in m/s and rad/s in the
//! scene's `[input] frame`, clutch 0 (closed) or 1 (open: hold). A command is fresh at
//! the first tick at or after its t and stays in force (zero-order hold) until the next
//! one or the input's time-out; a gap longer than the time-out is a silence, and the end
//! of the file is one too. `nan` or `inf` values parse, and the runtime refuses them (the
//! way to record a faulty master).

use std::path::{Path, PathBuf};

use fulcrum_core::{CommandFrame, InputSource, ModelError, OperatorCommand};

/// A recorded stream of operator commands.
#[derive(Clone, Debug)]
pub struct Recorded {
    name: String,
    rows: Vec<(f64, OperatorCommand)>,
    next: usize,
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

/// The columns a recording has, in order (`clutch` optional).
pub const COLUMNS: [&str; 8] = ["t", "vx", "vy", "vz", "wx", "wy", "wz", "clutch"];

impl Recorded {
    /// Reads `path`; the commands are in `frame`.
    pub fn open(path: &Path, frame: CommandFrame) -> Result<Self, RecordingError> {
        let text = std::fs::read_to_string(path).map_err(|e| RecordingError {
            path: path.to_path_buf(),
            line: 0,
            message: format!("cannot read the recording: {e}"),
        })?;
        Self::parse(path, &text, frame)
    }

    /// Parses the text of a recording (`path` names it in errors).
    pub fn parse(path: &Path, text: &str, frame: CommandFrame) -> Result<Self, RecordingError> {
        let err = |line: usize, message: String| RecordingError {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = text.lines().enumerate();
        let header: Vec<&str> = match lines.next() {
            Some((_, h)) => h.split(',').map(str::trim).collect(),
            None => return Err(err(0, "empty file; expected a header line".into())),
        };
        if header.len() < 7 || header.len() > 8 || header[..] != COLUMNS[..header.len()] {
            return Err(err(
                1,
                format!(
                    "header `{}`; expected `t,vx,vy,vz,wx,wy,wz` or `t,vx,vy,vz,wx,wy,wz,clutch` (SI: s, m/s, rad/s)",
                    header.join(",")
                ),
            ));
        }
        let mut rows: Vec<(f64, OperatorCommand)> = Vec::new();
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
            let mut v = [0.0f64; 8];
            for (k, c) in cells.iter().enumerate() {
                v[k] = c.parse::<f64>().map_err(|_| {
                    err(
                        line_no,
                        format!("`{c}` in column `{}` is not a number", COLUMNS[k]),
                    )
                })?;
            }
            let t = v[0];
            if !t.is_finite() || rows.last().is_some_and(|(t0, _)| t <= *t0) {
                return Err(err(
                    line_no,
                    format!("t = {t} s: times must be finite and increasing"),
                ));
            }
            let clutch = if header.len() == 8 {
                match v[7] {
                    0.0 => false,
                    1.0 => true,
                    x => {
                        return Err(err(
                            line_no,
                            format!("clutch = {x}: 0 (closed) or 1 (open)"),
                        ))
                    }
                }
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
        if rows.is_empty() {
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
            rows,
            next: 0,
        })
    }

    /// The commands, with their times.
    pub fn rows(&self) -> &[(f64, OperatorCommand)] {
        &self.rows
    }
}

impl InputSource for Recorded {
    fn name(&self) -> &str {
        &self.name
    }
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        // Every command due by `t`; the latest is the one in force. (At 100 Hz ticks and a
        // faster recording, the ones in between are skipped, as a sampled master's are.)
        let mut fresh = None;
        // A tick's time is k·ΔT in floating point: a command recorded at that instant is
        // due at that tick even when the product lands a few ulps below it.
        let due = t + 1e-9;
        while self.next < self.rows.len() && self.rows[self.next].0 <= due {
            fresh = Some(self.rows[self.next].1);
            self.next += 1;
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
