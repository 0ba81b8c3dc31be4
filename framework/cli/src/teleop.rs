//! `fulcrum teleop SCENE`: the keyboard as the operator's master, and a terminal screen
//! showing each joint against its limits, the task outputs (the fixtures' distances, the
//! suture's drift), the operator's input and the operating state. The run is the scene's
//! own (`fulcrum run`), in real time, with the keyboard as its input source; `q` stops it
//! in a controlled way (the same stop sequence as every ending: `ended` = `stopped`).
//!
//! Keys (world frame): `d`/`a` ±x, `w`/`s` ±y, `r`/`f` ±z, `z`/`x` ± rotation about z,
//! space toggles the clutch, `q` (or Ctrl-C) stops. A terminal reports key presses, not releases: a
//! key moves the gripper while it repeats (held keys repeat every ~30 ms) and for
//! [`HOLD`] after its last repeat; the keyboard sends its state at 50 Hz, so it is never
//! silent while the program runs.
//!
//! Terminal handling is plain termios and ANSI escapes (no dependency): raw mode while the
//! run goes on, restored on every exit path by a guard.

use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_utils::atomic::AtomicCell;
use fulcrum_core::{CommandFrame, InputSource, ModelError, Motion, OperatorCommand};
use fulcrum_runtime::{ChangeEvent, Record, Sink};

/// How long a key press keeps moving the gripper after its last repeat.
pub const HOLD: Duration = Duration::from_millis(150);

/// The twist direction of a key, if it moves (unit speeds: scaled by the caller).
pub fn key_direction(key: u8) -> Option<[f64; 6]> {
    Some(match key {
        b'd' => [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        b'a' => [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        b'w' => [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        b's' => [0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        b'r' => [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        b'f' => [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
        b'z' => [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        b'x' => [0.0, 0.0, 0.0, 0.0, 0.0, -1.0],
        _ => return None,
    })
}

/// The keyboard's latest command, handed from its thread to the optimizer loop.
type Latest = Arc<AtomicCell<(u64, OperatorCommand)>>;

/// The keyboard as an input source: `poll` reads the latest command its thread stored.
pub struct KeyboardSource {
    cell: Latest,
    last: u64,
}

impl InputSource for KeyboardSource {
    fn name(&self) -> &str {
        "keyboard"
    }
    fn poll(&mut self, _t: f64) -> Result<Option<OperatorCommand>, ModelError> {
        let (seq, cmd) = self.cell.load();
        if seq == self.last {
            return Ok(None);
        }
        self.last = seq;
        Ok(Some(cmd))
    }
}

/// Raw mode on a terminal, restored on drop.
struct RawTerminal {
    fd: i32,
    saved: libc::termios,
}

impl RawTerminal {
    fn enter(fd: i32) -> Result<Self, String> {
        // SAFETY: a zeroed termios is valid storage; tcgetattr fills it.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(fd, &mut t) != 0 {
                return Err(format!(
                    "fulcrum teleop needs a terminal on its standard input: {}",
                    std::io::Error::last_os_error()
                ));
            }
            let saved = t;
            // ISIG off too: Ctrl-C and Ctrl-\ arrive as keys (a controlled stop, like `q`)
            // instead of killing the process with the terminal still raw.
            t.c_lflag &= !(libc::ICANON | libc::ECHO | libc::ISIG);
            t.c_cc[libc::VMIN] = 0;
            t.c_cc[libc::VTIME] = 0;
            if libc::tcsetattr(fd, libc::TCSANOW, &t) != 0 {
                return Err(format!(
                    "cannot put the terminal in raw mode: {}",
                    std::io::Error::last_os_error()
                ));
            }
            Ok(RawTerminal { fd, saved })
        }
    }
}

impl Drop for RawTerminal {
    fn drop(&mut self) {
        // SAFETY: restores the settings read in `enter` on the same descriptor.
        unsafe {
            libc::tcsetattr(self.fd, libc::TCSANOW, &self.saved);
        }
    }
}

/// What the screen shows besides the latest record.
#[derive(Clone, Debug)]
pub struct ScreenInfo {
    /// Scene name.
    pub scene: String,
    /// Joints: name, kind, lower, upper (SI).
    pub joints: Vec<(String, Motion, f64, f64)>,
    /// Task output names, in record order.
    pub outputs: Vec<String>,
}

/// The telemetry sink of a teleoperated run: the run's reporter, and the latest record for
/// the screen.
pub struct Tee<'a> {
    /// The run's own sink.
    pub inner: &'a mut dyn Sink,
    /// The latest record.
    pub screen: Arc<AtomicCell<Option<Record>>>,
}

impl Sink for Tee<'_> {
    fn record(&mut self, r: &Record) {
        self.inner.record(r);
        self.screen.store(Some(*r));
    }
    fn flush(&mut self) {
        self.inner.flush();
    }
    fn error(&self) -> Option<String> {
        self.inner.error()
    }
    fn event(&mut self, e: &ChangeEvent) {
        self.inner.event(e);
    }
}

/// The keyboard and the screen of one run; stopped by [`Console::finish`].
pub struct Console {
    done: Arc<AtomicBool>,
    keys: Option<std::thread::JoinHandle<()>>,
    screen: Option<std::thread::JoinHandle<()>>,
    /// The latest record, for the run's sink.
    pub latest: Arc<AtomicCell<Option<Record>>>,
    _raw: RawTerminal,
}

/// Starts the keyboard and screen threads; returns the console and the input source.
pub fn start(
    info: ScreenInfo,
    linear: f64,
    angular: f64,
    stop: &'static AtomicI32,
) -> Result<(Console, KeyboardSource), String> {
    let raw = RawTerminal::enter(0)?;
    let done = Arc::new(AtomicBool::new(false));
    let cell: Latest = Arc::new(AtomicCell::new((0, OperatorCommand::world([0.0; 6]))));
    let latest: Arc<AtomicCell<Option<Record>>> = Arc::new(AtomicCell::new(None));
    let keys = {
        let (done, cell) = (Arc::clone(&done), Arc::clone(&cell));
        std::thread::spawn(move || key_loop(&done, &cell, linear, angular, stop))
    };
    let screen = {
        let (done, latest) = (Arc::clone(&done), Arc::clone(&latest));
        std::thread::spawn(move || screen_loop(&done, &latest, &info))
    };
    Ok((
        Console {
            done,
            keys: Some(keys),
            screen: Some(screen),
            latest,
            _raw: raw,
        },
        KeyboardSource { cell, last: 0 },
    ))
}

impl Console {
    /// Stops both threads and gives the terminal back.
    pub fn finish(mut self) {
        self.done.store(true, Ordering::Release);
        for h in [self.keys.take(), self.screen.take()].into_iter().flatten() {
            let _ = h.join();
        }
        // The screen's last frame stays; the run's report follows below it.
        println!();
    }
}

fn key_loop(done: &AtomicBool, cell: &Latest, linear: f64, angular: f64, stop: &AtomicI32) {
    let mut seq = 0u64;
    let mut clutch = false;
    let mut last: Option<(Instant, [f64; 6])> = None;
    let mut buf = [0u8; 64];
    while !done.load(Ordering::Acquire) {
        // SAFETY: reads into a local buffer from standard input (non-blocking: VMIN = 0).
        let n = unsafe { libc::read(0, buf.as_mut_ptr().cast(), buf.len()) };
        for &k in buf.iter().take(n.max(0) as usize) {
            match k {
                // q, or Ctrl-C / Ctrl-\ (raw mode delivers them as bytes).
                b'q' | b'Q' | 0x03 | 0x1c => {
                    stop.store(fulcrum_runtime::STOP_BY_OPERATOR, Ordering::Release);
                    return;
                }
                b' ' => clutch = !clutch,
                k => {
                    if let Some(d) = key_direction(k) {
                        last = Some((Instant::now(), d));
                    }
                }
            }
        }
        let twist = match last {
            Some((at, d)) if at.elapsed() <= HOLD => [
                d[0] * linear,
                d[1] * linear,
                d[2] * linear,
                d[3] * angular,
                d[4] * angular,
                d[5] * angular,
            ],
            _ => [0.0; 6],
        };
        seq += 1;
        cell.store((
            seq,
            OperatorCommand {
                twist,
                frame: CommandFrame::World,
                clutch,
                deadman: true,
            },
        ));
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A bar of `width` characters with a marker at `x` between `lo` and `hi`.
fn bar(x: f64, lo: f64, hi: f64, width: usize) -> String {
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return format!("[{}]", " ".repeat(width));
    }
    let f = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    let at = ((f * (width - 1) as f64).round() as usize).min(width - 1);
    let mut s: Vec<char> = vec!['-'; width];
    s[at] = '#';
    format!("[{}]", s.into_iter().collect::<String>())
}

fn screen_loop(done: &AtomicBool, latest: &AtomicCell<Option<Record>>, info: &ScreenInfo) {
    let mut out = std::io::stdout();
    while !done.load(Ordering::Acquire) {
        if let Some(r) = latest.load() {
            let _ = out.write_all(render(&r, info).as_bytes());
            let _ = out.flush();
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One frame of the screen.
pub fn render(r: &Record, info: &ScreenInfo) -> String {
    let mut s = String::from("\x1b[H\x1b[2J");
    let input = fulcrum_core::InputState::try_from(r.input_state)
        .map(|i| i.name())
        .unwrap_or("none");
    s.push_str(&format!(
        "fulcrum teleop {}   t = {:.2} s   state {}   input {}\r\n",
        info.scene,
        r.t,
        r.state.name(),
        input
    ));
    s.push_str("keys: d/a ±x  w/s ±y  r/f ±z  z/x ±rot z  space clutch  q stop\r\n\r\n");
    for (j, (name, motion, lo, hi)) in info.joints.iter().enumerate() {
        let (v, unit, k) = match motion {
            Motion::Linear => (r.setpoint[j], "mm", 1e3),
            Motion::Angular => (r.setpoint[j], "deg", 180.0 / std::f64::consts::PI),
        };
        let at_limit = (v - lo).abs() < 1e-6 || (v - hi).abs() < 1e-6;
        s.push_str(&format!(
            "{name:<10} {:>10.3} {unit:<3} {} {}\r\n",
            v * k,
            bar(v, *lo, *hi, 30),
            if at_limit { "AT LIMIT" } else { "" }
        ));
    }
    s.push_str(&format!(
        "\r\ngripper   {:>9.3} {:>9.3} {:>9.3} mm\r\n",
        r.gripper_cmd[0] * 1e3,
        r.gripper_cmd[1] * 1e3,
        r.gripper_cmd[2] * 1e3
    ));
    for (name, v) in info.outputs.iter().zip(r.outputs.iter()) {
        let active = name.ends_with("min_distance") && v.abs() < 1e-6;
        s.push_str(&format!(
            "{name:<28} {v:>12.6e}{}\r\n",
            if active { "  ACTIVE" } else { "" }
        ));
    }
    s
}
