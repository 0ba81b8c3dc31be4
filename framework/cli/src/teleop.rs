//! `fulcrum teleop SCENE`: the keyboard as the operator's master, and a terminal screen
//! showing each joint against its limits, the task outputs (the fixtures' distances, the
//! suture's drift), the operator's input and the operating state. The run is the scene's
//! own (`fulcrum run`), in real time, with the keyboard as its input source; `q` stops it
//! in a controlled way (the same stop sequence as every ending: `ended` = `stopped`).
//!
//! Keys (world frame): `d`/`a` ±x, `w`/`s` ±y, `r`/`f` ±z, `z`/`x` ± rotation about z,
//! space toggles the clutch, Tab switches to the next tool in a scene whose `[input]`
//! drives several (`tools = [...]`: the keys move the selected tool, the others are sent
//! zero twist and hold), `q` (or Ctrl-C) stops. `:` opens a prompt for a live
//! parameter change, `task.parameter = value` (the value as the scene writes it; a bare
//! `6 mm` is read as the string `"6 mm"`), Enter sends it, Esc drops it; while the prompt
//! is open the keys type and the gripper holds (the keyboard sends zero). The screen shows
//! the last change's outcome, applied with its tick or refused with the reason. A terminal reports key presses, not releases: a
//! key moves the gripper while it repeats (held keys repeat every ~30 ms) and for
//! [`HOLD`] after its last repeat; the keyboard sends its state at 50 Hz, so it is never
//! silent while the program runs.
//!
//! Terminal handling is plain termios and ANSI escapes (no dependency): raw mode while the
//! run goes on, restored on every exit path by a guard.

use fulcrum_lifecycle::outln;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_utils::atomic::AtomicCell;
use fulcrum_core::{CommandFrame, Motion, OperatorCommand};
use fulcrum_host::Scene;
use fulcrum_launch::Launch;
use fulcrum_lifecycle::FrontEnd;
use fulcrum_runtime::{ChangeEvent, ChangeRequest, ChangeSource, Ended, Record, RunReport, Sink};

/// The keyboard console as a run's front end: the keys are the operator's input of the
/// scene's `teleop` task, the prompt adds live changes to the scene's schedule, the screen
/// shows every record. The terminal is raw from `attach` until the loops stop.
#[derive(Default)]
pub struct Keyboard {
    console: Option<Console>,
}

impl FrontEnd for Keyboard {
    fn name(&self) -> &str {
        "keyboard"
    }

    fn open(&mut self, scene: &Scene) -> Result<(), String> {
        if scene.tasks.iter().any(|t| t.plugin.0 == "teleop") {
            return Ok(());
        }
        Err(format!(
            "fulcrum teleop: scene `{}` has no `teleop` task to turn the keyboard into motion \
             (add a `[[task]]` with `plugin = \"teleop\"`; docs/teleop.md)",
            scene.name
        ))
    }

    fn attach(&mut self, scene: &Scene, launch: &mut Launch) -> Result<(), String> {
        let info = ScreenInfo {
            scene: scene.name.clone(),
            joints: launch
                .controller
                .chain()
                .joints()
                .iter()
                .map(|j| (j.name.clone(), j.motion, j.lower, j.upper))
                .collect(),
            outputs: launch.outputs.clone(),
            tools: launch.input_tools.clone(),
        };
        let spec = scene.input.as_ref();
        let (linear, angular) =
            spec.map_or((2e-3, 5f64.to_radians()), |s| (s.speed, s.angular_speed));
        let (console, source, mut changes) =
            start(info, linear, angular, &fulcrum_lifecycle::signals::STOP)?;
        launch.input = Some(fulcrum_launch::operator(scene, Box::new(source)));
        changes.schedule = launch.changes.take();
        launch.changes = Some(Box::new(changes));
        self.console = Some(console);
        Ok(())
    }

    fn sink<'a>(&'a mut self, reporter: &'a mut dyn Sink) -> Box<dyn Sink + 'a> {
        match &self.console {
            Some(c) => Box::new(Tee {
                inner: reporter,
                screen: Arc::clone(&c.latest),
                last_change: Arc::clone(&c.last_change),
            }),
            None => Box::new(reporter),
        }
    }

    fn stopped(&mut self) {
        if let Some(c) = self.console.take() {
            c.finish();
        }
    }

    fn finish(&mut self, _: &RunReport, _: &Ended) {}

    fn report(&self) -> Vec<String> {
        Vec::new()
    }
}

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
type Latest = fulcrum_input::LatestCell;

/// The keyboard as an input source: `poll` reads the latest command its thread stored.
pub type KeyboardSource = fulcrum_input::LatestSource;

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
    /// The tools the keyboard drives, Tab to switch (`[input] tools`; empty: one).
    pub tools: Vec<String>,
}

/// The telemetry sink of a teleoperated run: the run's reporter, and the latest record for
/// the screen.
pub struct Tee<'a> {
    /// The run's own sink.
    pub inner: &'a mut dyn Sink,
    /// The latest record.
    pub screen: Arc<AtomicCell<Option<Record>>>,
    /// The last change's outcome, for the screen.
    pub last_change: Arc<std::sync::Mutex<String>>,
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
        let r = &e.request;
        let text = match &e.outcome {
            Ok(v) => format!(
                "change at tick {}: {}.{} = {}: applied, {v}",
                e.tick, r.task, r.parameter, r.value
            ),
            Err(why) => format!(
                "change at tick {}: {}.{} = {}: REFUSED: {why}",
                e.tick, r.task, r.parameter, r.value
            ),
        };
        if let Ok(mut last) = self.last_change.lock() {
            *last = text;
        }
    }
}

/// Reads a prompt line `task.parameter = value` into a change request. A value that is
/// not already a TOML number, boolean, string or array is taken as a string (`6 mm` →
/// `"6 mm"`).
pub fn parse_prompt(line: &str) -> Result<ChangeRequest, String> {
    let (lhs, value) = line
        .split_once('=')
        .ok_or("a change is `task.parameter = value`, e.g. `lump.radius = 6 mm`")?;
    let (task, parameter) = lhs
        .trim()
        .split_once('.')
        .ok_or("a change is `task.parameter = value`, e.g. `lump.radius = 6 mm`")?;
    let value = value.trim();
    if task.trim().is_empty() || parameter.trim().is_empty() || value.is_empty() {
        return Err("a change is `task.parameter = value`, e.g. `lump.radius = 6 mm`".into());
    }
    let literal = value.parse::<f64>().is_ok()
        || value == "true"
        || value == "false"
        || value.starts_with('"')
        || value.starts_with('[');
    let value = if literal {
        value.to_string()
    } else {
        format!("\"{}\"", value.replace('\\', "\\\\").replace('"', "\\\""))
    };
    Ok(ChangeRequest {
        task: task.trim().to_string(),
        parameter: parameter.trim().to_string(),
        value,
    })
}

/// The prompt's changes as a change source, after the scene's own schedule.
pub struct PromptChanges {
    rx: crossbeam_channel::Receiver<ChangeRequest>,
    /// The scene's `[[change]]` schedule, if any.
    pub schedule: Option<Box<dyn ChangeSource>>,
}

impl ChangeSource for PromptChanges {
    fn poll(&mut self, t: f64) -> Option<ChangeRequest> {
        if let Some(s) = self.schedule.as_mut() {
            if let Some(r) = s.poll(t) {
                return Some(r);
            }
        }
        self.rx.try_recv().ok()
    }
}

/// The keyboard and the screen of one run; stopped by [`Console::finish`].
pub struct Console {
    done: Arc<AtomicBool>,
    keys: Option<std::thread::JoinHandle<()>>,
    screen: Option<std::thread::JoinHandle<()>>,
    /// The latest record, for the run's sink.
    pub latest: Arc<AtomicCell<Option<Record>>>,
    /// The last change's outcome, for the run's sink.
    pub last_change: Arc<std::sync::Mutex<String>>,
    _raw: RawTerminal,
}

/// What the key thread shares with the screen: the prompt being typed (None: closed).
type Prompt = Arc<std::sync::Mutex<Option<String>>>;

/// Starts the keyboard and screen threads; returns the console, the input source and the
/// prompt's change source.
pub fn start(
    info: ScreenInfo,
    linear: f64,
    angular: f64,
    stop: &'static AtomicI32,
) -> Result<(Console, KeyboardSource, PromptChanges), String> {
    let raw = RawTerminal::enter(0)?;
    let done = Arc::new(AtomicBool::new(false));
    let cells: Vec<Latest> = (0..info.tools.len().max(1))
        .map(|_| fulcrum_input::latest_cell())
        .collect();
    let selected = Arc::new(AtomicUsize::new(0));
    let latest: Arc<AtomicCell<Option<Record>>> = Arc::new(AtomicCell::new(None));
    let last_change = Arc::new(std::sync::Mutex::new(String::new()));
    let prompt: Prompt = Arc::new(std::sync::Mutex::new(None));
    let (tx, rx) = crossbeam_channel::bounded(16);
    let keys = {
        let (done, cells, prompt, last, selected) = (
            Arc::clone(&done),
            cells.clone(),
            Arc::clone(&prompt),
            Arc::clone(&last_change),
            Arc::clone(&selected),
        );
        std::thread::spawn(move || {
            let keys = Keys {
                cells: &cells,
                selected: &selected,
                prompt: &prompt,
                changes: &tx,
                last_change: &last,
            };
            key_loop(&done, &keys, linear, angular, stop)
        })
    };
    let screen = {
        let (done, latest, prompt, last, selected) = (
            Arc::clone(&done),
            Arc::clone(&latest),
            Arc::clone(&prompt),
            Arc::clone(&last_change),
            Arc::clone(&selected),
        );
        std::thread::spawn(move || screen_loop(&done, &latest, &info, &prompt, &last, &selected))
    };
    Ok((
        Console {
            done,
            keys: Some(keys),
            screen: Some(screen),
            latest,
            last_change,
            _raw: raw,
        },
        KeyboardSource::tools("keyboard", cells),
        PromptChanges { rx, schedule: None },
    ))
}

/// What the key thread writes to.
struct Keys<'a> {
    /// One cell per tool.
    cells: &'a [Latest],
    /// The tool the keys move (Tab: the next).
    selected: &'a AtomicUsize,
    prompt: &'a Prompt,
    changes: &'a crossbeam_channel::Sender<ChangeRequest>,
    last_change: &'a std::sync::Mutex<String>,
}

impl Console {
    /// Stops both threads and gives the terminal back.
    pub fn finish(mut self) {
        self.done.store(true, Ordering::Release);
        for h in [self.keys.take(), self.screen.take()].into_iter().flatten() {
            let _ = h.join();
        }
        // The screen's last frame stays; the run's report follows below it.
        outln!();
    }
}

fn key_loop(done: &AtomicBool, keys: &Keys<'_>, linear: f64, angular: f64, stop: &AtomicI32) {
    let mut seq = 0u64;
    let mut drive = Driving::default();
    let mut buf = [0u8; 64];
    while !done.load(Ordering::Acquire) {
        // SAFETY: reads into a local buffer from standard input (non-blocking: VMIN = 0).
        let n = unsafe { libc::read(0, buf.as_mut_ptr().cast(), buf.len()) };
        let Ok(mut prompt) = keys.prompt.lock() else {
            return;
        };
        for &k in buf.iter().take(n.max(0) as usize) {
            // Ctrl-C / Ctrl-\ (raw mode delivers them as bytes) stop, prompt or not.
            if k == 0x03 || k == 0x1c {
                stop.store(fulcrum_runtime::STOP_BY_OPERATOR, Ordering::Release);
                return;
            }
            if prompt.is_some() {
                prompt_key(keys, &mut prompt, k);
                continue;
            }
            if drive.key(keys, &mut prompt, k) {
                stop.store(fulcrum_runtime::STOP_BY_OPERATOR, Ordering::Release);
                return;
            }
        }
        let typing = prompt.is_some();
        drop(prompt);
        let twist = drive.twist(typing, linear, angular);
        seq += 1;
        send(keys, seq, twist, drive.clutch);
        std::thread::sleep(Duration::from_millis(20));
    }
}

impl Keys<'_> {
    /// Shows `text` as the last change's outcome.
    fn say(&self, text: String) {
        if let Ok(mut l) = self.last_change.lock() {
            *l = text;
        }
    }
}

/// A key typed into the open prompt: Enter sends the change, Esc closes it.
fn prompt_key(keys: &Keys<'_>, prompt: &mut Option<String>, k: u8) {
    let Some(line) = prompt.as_mut() else {
        return;
    };
    match k {
        b'\r' | b'\n' => {
            let text = std::mem::take(line);
            *prompt = None;
            match parse_prompt(&text) {
                Ok(req) => {
                    if keys.changes.try_send(req).is_err() {
                        keys.say("change REFUSED: too many changes waiting".into());
                    } else {
                        keys.say(format!("change sent: {text}"));
                    }
                }
                Err(why) => keys.say(format!("change REFUSED: {why}")),
            }
        }
        0x1b => *prompt = None,
        0x7f | 0x08 => {
            line.pop();
        }
        k if (0x20..0x7f).contains(&k) && line.len() < 200 => line.push(k as char),
        _ => {}
    }
}

/// The operator's clutch and the last direction key, with when it was pressed.
#[derive(Default)]
struct Driving {
    clutch: bool,
    last: Option<(Instant, [f64; 6])>,
}

impl Driving {
    /// A key typed with the prompt closed; `true` when it quits.
    fn key(&mut self, keys: &Keys<'_>, prompt: &mut Option<String>, k: u8) -> bool {
        match k {
            b'q' | b'Q' => return true,
            b':' => {
                *prompt = Some(String::new());
                self.last = None;
            }
            b' ' => self.clutch = !self.clutch,
            b'\t' => {
                let n = keys.cells.len();
                let next = (keys.selected.load(Ordering::Acquire) + 1) % n;
                keys.selected.store(next, Ordering::Release);
                // A switch stops the motion the last key started.
                self.last = None;
            }
            k => {
                if let Some(d) = key_direction(k) {
                    self.last = Some((Instant::now(), d));
                }
            }
        }
        false
    }

    /// The twist of the last direction key while it is held (zero while typing).
    fn twist(&self, typing: bool, linear: f64, angular: f64) -> [f64; 6] {
        match self.last {
            Some((at, d)) if at.elapsed() <= HOLD && !typing => [
                d[0] * linear,
                d[1] * linear,
                d[2] * linear,
                d[3] * angular,
                d[4] * angular,
                d[5] * angular,
            ],
            _ => [0.0; 6],
        }
    }
}

/// Stores command `seq` in every tool's cell: `twist` for the selected tool.
fn send(keys: &Keys<'_>, seq: u64, twist: [f64; 6], clutch: bool) {
    let selected = keys.selected.load(Ordering::Acquire);
    for (k, cell) in keys.cells.iter().enumerate() {
        // The tools not selected are sent zero twist: their operator is there, holding.
        cell.store((
            seq,
            OperatorCommand {
                twist: if k == selected { twist } else { [0.0; 6] },
                frame: CommandFrame::World,
                clutch,
                deadman: true,
            },
        ));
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

fn screen_loop(
    done: &AtomicBool,
    latest: &AtomicCell<Option<Record>>,
    info: &ScreenInfo,
    prompt: &std::sync::Mutex<Option<String>>,
    last_change: &std::sync::Mutex<String>,
    selected: &AtomicUsize,
) {
    let mut out = std::io::stdout();
    while !done.load(Ordering::Acquire) {
        if let Some(r) = latest.load() {
            let mut frame = render(&r, info, selected.load(Ordering::Acquire));
            if let Ok(l) = last_change.lock() {
                if !l.is_empty() {
                    frame.push_str(&format!("\r\n{l}\r\n"));
                }
            }
            if let Ok(p) = prompt.lock() {
                if let Some(line) = p.as_ref() {
                    frame.push_str(&format!("\r\nchange> {line}_\r\n"));
                }
            }
            let _ = out.write_all(frame.as_bytes());
            let _ = out.flush();
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One frame of the screen; `selected`: the tool the keys move.
pub fn render(r: &Record, info: &ScreenInfo, selected: usize) -> String {
    let mut s = String::from("\x1b[H\x1b[2J");
    let input = fulcrum_core::InputState::try_from(r.tool_inputs[0].0)
        .map(|i| i.name())
        .unwrap_or("none");
    s.push_str(&format!(
        "fulcrum teleop {}   t = {:.2} s   state {}   input {}\r\n",
        info.scene,
        r.t,
        r.state.name(),
        input
    ));
    s.push_str(
        "keys: d/a ±x  w/s ±y  r/f ±z  z/x ±rot z  space clutch  : change a parameter  q stop\r\n",
    );
    if info.tools.len() > 1 {
        let names: Vec<String> = info
            .tools
            .iter()
            .enumerate()
            .map(|(k, t)| {
                if k == selected {
                    format!("[{t}]")
                } else {
                    t.clone()
                }
            })
            .collect();
        s.push_str(&format!("tool: {}   (Tab: next tool)\r\n", names.join(" ")));
    }
    s.push_str("\r\n");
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prompt_line_becomes_a_change_in_the_scene_syntax() {
        let r = parse_prompt(" lump.radius = 6 mm ").unwrap();
        assert_eq!((r.task.as_str(), r.parameter.as_str()), ("lump", "radius"));
        assert_eq!(r.value, "\"6 mm\"");
        assert_eq!(parse_prompt("t.scale_linear = 0.5").unwrap().value, "0.5");
        assert_eq!(parse_prompt("t.on = true").unwrap().value, "true");
        assert_eq!(
            parse_prompt(r#"s.origin = ["1 mm", "0 mm", "0 mm"]"#)
                .unwrap()
                .value,
            r#"["1 mm", "0 mm", "0 mm"]"#
        );
        assert_eq!(parse_prompt(r#"s.x = a"b"#).unwrap().value, r#""a\"b""#);
        for bad in [
            "lump.radius",
            "radius = 6 mm",
            ".radius = 1",
            "lump. = 1",
            "lump.radius =",
        ] {
            assert!(parse_prompt(bad).is_err(), "{bad}");
        }
    }
}
