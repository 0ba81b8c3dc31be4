//! The Zenoh console bridge: a console on another machine (or another process) drives a
//! run and watches it over Zenoh, with topics named after the CRTK conventions of the
//! dVRK so that existing consoles map onto them. Under `fulcrum/<scene name>/`:
//!
//! | topic             | way | payload (JSON, SI)                                                       |
//! |-------------------|-----|--------------------------------------------------------------------------|
//! | `servo_cv`        | in  | `{"console": "id", "linear": [vx,vy,vz], "angular": [wx,wy,wz], "frame"?, "clutch"?, "deadman"?}` |
//! | `take`            | in  | `{"console": "id"}`: hand the robot to this console (see below)         |
//! | `set`             | in  | `{"task": "...", "parameter": "...", "value": "2e-4 mm"}`                |
//! | `measured_cp`     | out | `{"t", "tick", "position": [x,y,z], "rotation": [[..],[..],[..]]}` each optimizer tick |
//! | `measured_js`     | out | `{"t", "tick", "name": [...], "position": [...]}` each optimizer tick     |
//! | `operating_state` | out | `{"state": "ENABLED"/"DISABLED"/"FAULT", "reason"}` on change, each 100 ticks, at the end |
//! | `events`          | out | each `set`: applied (with its tick and the value in SI) or refused (why)  |
//!
//! In a scene whose `[input]` drives several tools (`tools = ["left", "right"]`), each tool
//! has its own `servo_cv`, `take` and `measured_cp` under `fulcrum/<scene>/<tool>/` (its
//! own console holds it; the events a tool's topics cause name it in `tool`); `set`,
//! `measured_js`, `operating_state`, `events` and the gripper's `measured_cp` stay under
//! `fulcrum/<scene>/`.
//!
//! What crosses into the control loops does so without blocking them: `servo_cv` is a
//! latest-value cell the optimizer reads once per tick (through the runtime's operator
//! checks: NaN refused, silence past the time-out holds, clutch holds), `set` a bounded
//! channel the optimizer drains between two ticks. A message that cannot be read is
//! refused: an unreadable `servo_cv` holds the operator (as a NaN would: the operator's
//! intent is unknown), an unreadable `set` is answered on `events` and changes nothing.
//!
//! One console holds the robot at a time: the first whose `servo_cv` the bridge reads
//! (each names itself in `console`, 1 to 64 characters; a `servo_cv` without it is
//! refused). The commands of any other console are refused and counted, and it is told so
//! on `events` (`{"refused": "servo_cv", "console", "holder", "reason"}`, at its first
//! refused command and every 100th after): two consoles sending twists used to
//! interleave. A `take` hands the robot over when its holder is idle (its clutch open, its
//! deadman released, or silent past the scene's input time-out), and is refused on
//! `events` while the holder commands. Messages are bounded before they are read:
//! `servo_cv` and `take` at [`MAX_COMMAND_BYTES`], `set` at [`MAX_SET_BYTES`], and the
//! session's transport at [`MAX_MESSAGE_BYTES`] (a 10 MB `set` once cost 130 MB of
//! memory that stayed).
//!
//! What goes out is published by the telemetry loop after the run's own log has the
//! record: the log is the record of the run, the network a best-effort view of it (a slow
//! console loses messages, never stalls the run).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use fulcrum_core::{CommandFrame, OperatorCommand};
use fulcrum_runtime::{ChangeEvent, ChangeRequest, ChangeSource, OperatingState, Record, Sink};
use serde_json::{json, Value};
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::Wait;

/// Most `set` requests waiting for the next tick; more are refused on `events`.
pub const SET_QUEUE: usize = 64;

/// `operating_state` is published on change and every this many optimizer ticks.
pub const STATE_EVERY: u64 = 100;

/// The largest `servo_cv` or `take` message read, bytes (a command is a hundred).
pub const MAX_COMMAND_BYTES: usize = 1024;
/// The largest `set` message read, bytes (a value with its unit, or a short array).
pub const MAX_SET_BYTES: usize = 16 * 1024;
/// The largest message the session's transport reassembles, bytes: anything larger is
/// dropped before it takes memory.
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;
/// The longest console name.
pub const MAX_CONSOLE_NAME: usize = 64;
/// A console refused is told again at every this many refused commands.
pub const TELL_EVERY: u64 = 100;

/// Where the bridge listens and connects (`tcp/HOST:PORT`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Endpoints {
    /// Endpoints to listen on (a console connects to one).
    pub listen: Vec<String>,
    /// Endpoints to connect to (a console or router that listens).
    pub connect: Vec<String>,
}

/// The Zenoh configuration of the bridge: a peer with exactly these endpoints, multicast
/// and gossip scouting off (nothing is discovered, nothing leaves the endpoints named).
pub fn config(e: &Endpoints) -> Result<zenoh::Config, String> {
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        // A peer listens on every interface by default: only what was asked.
        ("listen/endpoints", list(&e.listen)),
        ("connect/endpoints", list(&e.connect)),
        (
            "transport/link/rx/max_message_size",
            MAX_MESSAGE_BYTES.to_string(),
        ),
    ] {
        c.insert_json5(key, &value)
            .map_err(|err| format!("zenoh configuration {key} = {value}: {err}"))?;
    }
    Ok(c)
}

/// Counts of what the bridge received and sent.
#[derive(Debug, Default)]
pub struct Counts {
    /// `servo_cv` messages received.
    pub commands: AtomicU64,
    /// Of those, unreadable (held as refused).
    pub bad_commands: AtomicU64,
    /// Of those, from a console that does not hold the robot (refused).
    pub other_consoles: AtomicU64,
    /// Hand-overs (`take` granted).
    pub handovers: AtomicU64,
    /// `set` messages received.
    pub sets: AtomicU64,
    /// Of those, unreadable or over the queue (refused at once).
    pub bad_sets: AtomicU64,
    /// Messages published.
    pub published: AtomicU64,
    /// Publications that failed.
    pub publish_errors: AtomicU64,
}

/// The console a message names (`"console": "id"`).
fn console_of(obj: &serde_json::Map<String, Value>, topic: &str) -> Result<String, String> {
    match obj.get("console").and_then(Value::as_str) {
        Some(c) if !c.is_empty() && c.len() <= MAX_CONSOLE_NAME => Ok(c.to_string()),
        _ => Err(format!(
            "{topic}: `console` must name the console sending it (1 to {MAX_CONSOLE_NAME} characters)"
        )),
    }
}

/// Reads a `take` message: the console asking for the robot.
pub fn parse_take(bytes: &[u8]) -> Result<String, String> {
    if bytes.len() > MAX_COMMAND_BYTES {
        return Err(format!(
            "take: {} bytes, over {MAX_COMMAND_BYTES}",
            bytes.len()
        ));
    }
    let v: Value = serde_json::from_slice(bytes).map_err(|e| format!("take is not JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("take must be an object {\"console\": \"id\"}")?;
    console_of(obj, "take")
}

/// Reads a `servo_cv` message: the console that sent it and its command (in `frame` when
/// it names none).
pub fn parse_servo_cv(
    bytes: &[u8],
    frame: CommandFrame,
) -> Result<(String, OperatorCommand), String> {
    if bytes.len() > MAX_COMMAND_BYTES {
        return Err(format!(
            "servo_cv: {} bytes, over {MAX_COMMAND_BYTES}",
            bytes.len()
        ));
    }
    let v: Value =
        serde_json::from_slice(bytes).map_err(|e| format!("servo_cv is not JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("servo_cv must be an object {\"console\", \"linear\": [..], \"angular\": [..]}")?;
    for k in obj.keys() {
        if !["console", "linear", "angular", "frame", "clutch", "deadman"].contains(&k.as_str()) {
            return Err(format!(
                "servo_cv: unknown key `{k}` (console, linear, angular, frame, clutch, deadman)"
            ));
        }
    }
    let console = console_of(obj, "servo_cv")?;
    let triple = |key: &str| -> Result<[f64; 3], String> {
        let a = obj
            .get(key)
            .and_then(Value::as_array)
            .filter(|a| a.len() == 3)
            .ok_or_else(|| format!("servo_cv: `{key}` must be an array of 3 numbers"))?;
        let mut out = [0.0; 3];
        for (o, x) in out.iter_mut().zip(a) {
            *o = x
                .as_f64()
                .ok_or_else(|| format!("servo_cv: `{key}` must be an array of 3 numbers"))?;
        }
        Ok(out)
    };
    let (l, w) = (triple("linear")?, triple("angular")?);
    let frame = match obj.get("frame") {
        None => frame,
        Some(f) => {
            let name = f.as_str().unwrap_or("");
            *CommandFrame::ALL
                .iter()
                .find(|c| c.name() == name)
                .ok_or_else(|| {
                    format!("servo_cv: `frame` {f}: \"world\", \"tool\" or \"camera\"")
                })?
        }
    };
    let flag = |key: &str, default: bool| -> Result<bool, String> {
        match obj.get(key) {
            None => Ok(default),
            Some(b) => b
                .as_bool()
                .ok_or_else(|| format!("servo_cv: `{key}` must be true or false")),
        }
    };
    let cmd = OperatorCommand {
        twist: [l[0], l[1], l[2], w[0], w[1], w[2]],
        frame,
        clutch: flag("clutch", false)?,
        deadman: flag("deadman", true)?,
    };
    Ok((console, cmd))
}

/// Reads a `set` message into a change request: `value` as the scene would write it
/// (a string with its unit, a number, a boolean or an array of those).
pub fn parse_set(bytes: &[u8]) -> Result<ChangeRequest, String> {
    if bytes.len() > MAX_SET_BYTES {
        return Err(format!("set: {} bytes, over {MAX_SET_BYTES}", bytes.len()));
    }
    let v: Value = serde_json::from_slice(bytes).map_err(|e| format!("set is not JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("set must be an object {\"task\", \"parameter\", \"value\"}")?;
    for k in obj.keys() {
        if !["task", "parameter", "value"].contains(&k.as_str()) {
            return Err(format!("set: unknown key `{k}` (task, parameter, value)"));
        }
    }
    let text = |key: &str| -> Result<String, String> {
        obj.get(key)
            .and_then(Value::as_str)
            .map(str::to_string)
            .ok_or_else(|| format!("set: `{key}` must be a string"))
    };
    let value = obj.get("value").ok_or("set: no `value`")?;
    fn scalar(v: &Value) -> bool {
        match v {
            Value::String(_) | Value::Number(_) | Value::Bool(_) => true,
            Value::Array(a) => a.iter().all(scalar),
            _ => false,
        }
    }
    if !scalar(value) {
        return Err(format!(
            "set: `value` {value} must be a string (\"2e-4 mm\"), a number, a boolean or an array of those"
        ));
    }
    // JSON strings, numbers, booleans and arrays of them are TOML values as written
    // (serde_json escapes strings the way TOML basic strings read them).
    Ok(ChangeRequest {
        task: text("task")?,
        parameter: text("parameter")?,
        value: value.to_string(),
    })
}

/// The JSON of a change event on `events`.
pub fn event_json(e: &ChangeEvent) -> Value {
    let mut v = json!({
        "tick": e.tick,
        "t": e.t,
        "task": e.request.task,
        "parameter": e.request.parameter,
        "value": e.request.value,
        "applied": e.outcome.is_ok(),
    });
    match &e.outcome {
        Ok(applied) => v["result"] = json!(applied),
        Err(why) => v["reason"] = json!(why),
    }
    v
}

/// The latest `servo_cv` command and its sequence number.
type Latest = fulcrum_input::LatestCell;

/// Which console holds the robot: the first to command it, until a `take` while it is
/// idle. Pure bookkeeping (no I/O), so the rule is tested without a network.
#[derive(Debug, Default)]
pub struct Holder {
    console: Option<String>,
    /// When the holder's last command arrived (s on the bridge's clock) and whether it
    /// let go (clutch open or deadman released).
    last: Option<(f64, bool)>,
    /// Refused commands of other consoles, by name (at most [`Holder::TOLD`] names: a
    /// console sending under ever new names cannot grow it).
    refused: Vec<(String, u64)>,
}

impl Holder {
    /// Most other consoles whose refusals are counted by name.
    pub const TOLD: usize = 16;

    /// The console holding the robot, if any has commanded it yet.
    pub fn console(&self) -> Option<&str> {
        self.console.as_deref()
    }

    /// A command of `console` at `now`: `Ok` when it holds the robot (the first console
    /// to command does), else the reason, and whether to tell it (at its first refusal and
    /// every [`TELL_EVERY`]th).
    pub fn command(
        &mut self,
        console: &str,
        lets_go: bool,
        now: f64,
    ) -> Result<(), (String, bool)> {
        match self.console.as_deref() {
            None => self.console = Some(console.to_string()),
            Some(h) if h == console => {}
            Some(h) => {
                let reason = format!(
                    "console `{h}` holds the robot; a `take` from `{console}` hands it over once \
                     `{h}` is idle (clutch open, deadman released or silent)"
                );
                let n = match self.refused.iter_mut().find(|(c, _)| c == console) {
                    Some((_, n)) => {
                        *n += 1;
                        *n
                    }
                    None => {
                        if self.refused.len() == Self::TOLD {
                            self.refused.remove(0);
                        }
                        self.refused.push((console.to_string(), 1));
                        1
                    }
                };
                return Err((reason, n == 1 || n.is_multiple_of(TELL_EVERY)));
            }
        }
        self.last = Some((now, lets_go));
        Ok(())
    }

    /// A `take` of `console` at `now`, with the scene's input time-out `silence` (s): the
    /// console that held the robot before (`None`: nobody), or why not.
    pub fn take(
        &mut self,
        console: &str,
        now: f64,
        silence: f64,
    ) -> Result<Option<String>, String> {
        let idle = match self.last {
            None => true,
            Some((t, lets_go)) => lets_go || now - t > silence,
        };
        match self.console.as_deref() {
            Some(h) if h == console => Ok(Some(h.to_string())),
            Some(h) if !idle => Err(format!(
                "console `{h}` is commanding the robot: it opens its clutch, releases its deadman \
                 or stops sending, then `{console}` may take it"
            )),
            _ => {
                let before = self.console.replace(console.to_string());
                self.last = None;
                self.refused.retain(|(c, _)| c != console);
                Ok(before)
            }
        }
    }
}

/// An open bridge for one scene.
pub struct Bridge {
    session: zenoh::Session,
    prefix: String,
    /// One latest-command cell per tool (one for a scene of one stream).
    latest: Vec<Latest>,
    sets: Option<Receiver<ChangeRequest>>,
    counts: Arc<Counts>,
    _subscribers: Vec<Subscriber<()>>,
    out: Arc<Outlets>,
}

/// The publishers.
struct Outlets {
    measured_cp: Publisher<'static>,
    /// Per tool of a scene of several: `<prefix>/<tool>/measured_cp`.
    tool_cp: Vec<Publisher<'static>>,
    measured_js: Publisher<'static>,
    operating_state: Publisher<'static>,
    events: Publisher<'static>,
    counts: Arc<Counts>,
}

impl Outlets {
    /// Declares the publishers under `prefix`, in the order of the fields.
    fn declare(
        session: &zenoh::Session,
        prefix: &str,
        tools: &[String],
        counts: &Arc<Counts>,
    ) -> Result<Self, String> {
        let publisher = |topic: &str| -> Result<Publisher<'static>, String> {
            session
                .declare_publisher(format!("{prefix}/{topic}"))
                .encoding(Encoding::APPLICATION_JSON)
                .wait()
                .map_err(|e| format!("zenoh: cannot declare {prefix}/{topic}: {e}"))
        };
        Ok(Outlets {
            measured_cp: publisher("measured_cp")?,
            tool_cp: tools
                .iter()
                .map(|t| publisher(&format!("{t}/measured_cp")))
                .collect::<Result<_, _>>()?,
            measured_js: publisher("measured_js")?,
            operating_state: publisher("operating_state")?,
            events: publisher("events")?,
            counts: Arc::clone(counts),
        })
    }

    fn put(&self, p: &Publisher<'static>, v: &Value) {
        match p.put(v.to_string()).wait() {
            Ok(()) => self.counts.published.fetch_add(1, Ordering::Relaxed),
            Err(_) => self.counts.publish_errors.fetch_add(1, Ordering::Relaxed),
        };
    }
}

/// What every command subscriber of a bridge shares.
struct Context {
    counts: Arc<Counts>,
    out: Arc<Outlets>,
    frame: CommandFrame,
    silence: f64,
    clock: std::time::Instant,
}

/// One stream's command topics under `key` (`<prefix>` or `<prefix>/<tool>`): `servo_cv`
/// into `latest`, `take`, one holder for both. `tool` names it in the events it causes.
fn command_topics(
    session: &zenoh::Session,
    key: &str,
    tool: Option<&str>,
    latest: &Latest,
    ctx: &Arc<Context>,
) -> Result<[Subscriber<()>; 2], String> {
    let holder = Arc::new(std::sync::Mutex::new(Holder::default()));
    let tool: Option<String> = tool.map(str::to_string);
    let servo_cv = servo_cv_topic(session, key, tool.clone(), latest, ctx, &holder)?;
    let take = take_topic(session, key, tool, ctx, &holder)?;
    Ok([servo_cv, take])
}

/// The holder of one stream, shared by its `servo_cv` and `take` subscribers.
type SharedHolder = Arc<std::sync::Mutex<Holder>>;

/// `<key>/servo_cv`: each command its holder sends, or a NaN one for an unreadable
/// message, into `latest` with its sequence number.
fn servo_cv_topic(
    session: &zenoh::Session,
    key: &str,
    tool: Option<String>,
    latest: &Latest,
    ctx: &Arc<Context>,
    holder: &SharedHolder,
) -> Result<Subscriber<()>, String> {
    let (latest, ctx, holder) = (Arc::clone(latest), Arc::clone(ctx), Arc::clone(holder));
    let seq = AtomicU64::new(0);
    session
        .declare_subscriber(format!("{key}/servo_cv"))
        .callback(move |sample| {
            ctx.counts.commands.fetch_add(1, Ordering::Relaxed);
            let Some(cmd) = servo_cv_command(sample.payload(), &ctx, &holder, tool.as_deref())
            else {
                return;
            };
            let n = seq.fetch_add(1, Ordering::Relaxed) + 1;
            latest.store((n, cmd));
        })
        .wait()
        .map_err(|e| format!("zenoh: cannot subscribe to {key}/servo_cv: {e}"))
}

/// The command a `servo_cv` message carries: `None` when another console holds the
/// robot (counted, and told on `events` when [`Holder::command`] says so).
fn servo_cv_command(
    payload: &ZBytes,
    ctx: &Context,
    holder: &SharedHolder,
    tool: Option<&str>,
) -> Option<OperatorCommand> {
    let counts = &ctx.counts;
    // Bounded before it is copied or read.
    let read = if payload.len() > MAX_COMMAND_BYTES {
        Err(format!(
            "servo_cv: {} bytes, over {MAX_COMMAND_BYTES}",
            payload.len()
        ))
    } else {
        parse_servo_cv(&payload.to_bytes(), ctx.frame)
    };
    match read {
        Ok((console, cmd)) => {
            let lets_go = cmd.clutch || !cmd.deadman;
            let now = ctx.clock.elapsed().as_secs_f64();
            let held = holder
                .lock()
                .map_or(Ok(()), |mut h| h.command(&console, lets_go, now));
            if let Err((reason, tell)) = held {
                counts.other_consoles.fetch_add(1, Ordering::Relaxed);
                if tell {
                    let holder = holder
                        .lock()
                        .ok()
                        .and_then(|h| h.console().map(str::to_string));
                    let mut v = json!({"refused": "servo_cv", "console": console,
                        "holder": holder, "reason": reason});
                    if let Some(t) = tool {
                        v["tool"] = json!(t);
                    }
                    ctx.out.put(&ctx.out.events, &v);
                }
                return None;
            }
            Some(cmd)
        }
        Err(_) => {
            counts.bad_commands.fetch_add(1, Ordering::Relaxed);
            // Unreadable: the runtime refuses a non-finite command and
            // holds, as it does for NaN.
            Some(OperatorCommand::world([f64::NAN; 6]))
        }
    }
}

/// `<key>/take`: each request answered on `events`, granted or refused.
fn take_topic(
    session: &zenoh::Session,
    key: &str,
    tool: Option<String>,
    ctx: &Arc<Context>,
    holder: &SharedHolder,
) -> Result<Subscriber<()>, String> {
    let (holder, ctx) = (Arc::clone(holder), Arc::clone(ctx));
    session
        .declare_subscriber(format!("{key}/take"))
        .callback(move |sample| {
            let mut answer = take_answer(sample.payload(), &ctx, &holder);
            if let Some(t) = &tool {
                answer["tool"] = json!(t);
            }
            ctx.out.put(&ctx.out.events, &answer);
        })
        .wait()
        .map_err(|e| format!("zenoh: cannot subscribe to {key}/take: {e}"))
}

/// What a `take` message is answered: granted (and from whom), or why not.
fn take_answer(payload: &ZBytes, ctx: &Context, holder: &SharedHolder) -> Value {
    let asked = if payload.len() > MAX_COMMAND_BYTES {
        Err(format!(
            "take: {} bytes, over {MAX_COMMAND_BYTES}",
            payload.len()
        ))
    } else {
        parse_take(&payload.to_bytes())
    };
    let now = ctx.clock.elapsed().as_secs_f64();
    match asked {
        Err(why) => json!({"take": null, "granted": false, "reason": why}),
        Ok(console) => match holder.lock() {
            Err(_) => json!({"take": console, "granted": false, "reason": "the bridge failed"}),
            Ok(mut h) => match h.take(&console, now, ctx.silence) {
                Ok(before) => {
                    ctx.counts.handovers.fetch_add(1, Ordering::Relaxed);
                    json!({"take": console, "granted": true, "from": before})
                }
                Err(why) => json!({"take": console, "granted": false, "reason": why}),
            },
        },
    }
}

/// Refuses an endpoint the scene checks refuse, and a scene or tool name that cannot be
/// part of a Zenoh key.
fn check_names(scene: &str, endpoints: &Endpoints, tools: &[String]) -> Result<(), String> {
    for e in endpoints.listen.iter().chain(&endpoints.connect) {
        fulcrum_host::scene::check_endpoint(e)?;
    }
    for name in std::iter::once(scene).chain(tools.iter().map(String::as_str)) {
        if name.is_empty() || name.contains(['/', '*', '$', '?', '#']) {
            return Err(format!(
                "name `{name}` cannot be part of a Zenoh key (no `/`, `*`, `$`, `?`, `#`)"
            ));
        }
    }
    Ok(())
}

/// The command streams' keys, each with its tool: one under `prefix` without tools.
fn streams_of<'a>(prefix: &str, tools: &'a [String]) -> Vec<(String, Option<&'a str>)> {
    if tools.is_empty() {
        vec![(prefix.to_string(), None)]
    } else {
        tools
            .iter()
            .map(|t| (format!("{prefix}/{t}"), Some(t.as_str())))
            .collect()
    }
}

/// `<prefix>/set`: each readable change into `tx` for the next tick; the others refused on
/// `events`.
fn set_topic(
    session: &zenoh::Session,
    prefix: &str,
    counts: &Arc<Counts>,
    out: &Arc<Outlets>,
    tx: Sender<ChangeRequest>,
) -> Result<Subscriber<()>, String> {
    let (counts, out) = (Arc::clone(counts), Arc::clone(out));
    session
        .declare_subscriber(format!("{prefix}/set"))
        .callback(move |sample| {
            counts.sets.fetch_add(1, Ordering::Relaxed);
            let payload = sample.payload();
            if payload.len() > MAX_SET_BYTES {
                counts.bad_sets.fetch_add(1, Ordering::Relaxed);
                let why = format!("set: {} bytes, over {MAX_SET_BYTES}", payload.len());
                out.put(&out.events, &json!({"applied": false, "reason": why}));
                return;
            }
            let bytes = payload.to_bytes();
            if let Some(why) = set_refusal(&bytes, &tx) {
                counts.bad_sets.fetch_add(1, Ordering::Relaxed);
                let request = String::from_utf8_lossy(&bytes).into_owned();
                out.put(
                    &out.events,
                    &json!({"applied": false, "reason": why, "request": request}),
                );
            }
        })
        .wait()
        .map_err(|e| format!("zenoh: cannot subscribe to {prefix}/set: {e}"))
}

/// Queues a `set` request for the next tick, or says why not.
fn set_refusal(bytes: &[u8], tx: &Sender<ChangeRequest>) -> Option<String> {
    match parse_set(bytes) {
        Ok(req) => match tx.try_send(req) {
            Ok(()) => None,
            Err(TrySendError::Full(_)) => Some(format!(
                "{SET_QUEUE} changes already wait for the next tick"
            )),
            Err(TrySendError::Disconnected(_)) => Some("the run has ended".to_string()),
        },
        Err(why) => Some(why),
    }
}

impl Bridge {
    /// Opens a Zenoh session on `endpoints` and declares the scene's topics; `frame` is
    /// the frame of a `servo_cv` that names none, `silence` (s) the scene's input time-out,
    /// after which a silent console is idle and another may `take` the robot. `tools`: the
    /// scene's `[input] tools`, each with its own `servo_cv`, `take` and `measured_cp`
    /// under `fulcrum/<scene>/<tool>/` (empty: one stream, under `fulcrum/<scene>/`).
    pub fn open(
        scene: &str,
        endpoints: &Endpoints,
        frame: CommandFrame,
        silence: f64,
        tools: &[String],
    ) -> Result<Self, String> {
        check_names(scene, endpoints, tools)?;
        let session = zenoh::open(config(endpoints)?).wait().map_err(|e| {
            format!(
                "zenoh: cannot open a session on listen {:?} connect {:?}: {e}",
                endpoints.listen, endpoints.connect
            )
        })?;
        let prefix = format!("fulcrum/{scene}");
        let counts = Arc::new(Counts::default());
        let out = Arc::new(Outlets::declare(&session, &prefix, tools, &counts)?);
        let ctx = Arc::new(Context {
            counts: Arc::clone(&counts),
            out: Arc::clone(&out),
            frame,
            silence,
            clock: std::time::Instant::now(),
        });
        let mut latest = Vec::new();
        let mut subscribers = Vec::new();
        for (key, tool) in &streams_of(&prefix, tools) {
            let cell: Latest = fulcrum_input::latest_cell();
            subscribers.extend(command_topics(&session, key, *tool, &cell, &ctx)?);
            latest.push(cell);
        }
        let (tx, rx): (Sender<ChangeRequest>, Receiver<ChangeRequest>) =
            crossbeam_channel::bounded(SET_QUEUE);
        subscribers.push(set_topic(&session, &prefix, &counts, &out, tx)?);
        Ok(Bridge {
            session,
            prefix,
            latest,
            sets: Some(rx),
            counts,
            _subscribers: subscribers,
            out,
        })
    }

    /// The key prefix, `fulcrum/<scene>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The counts so far.
    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// `servo_cv` as the run's input source (one stream per tool).
    pub fn input(&self) -> ZenohInput {
        ZenohInput::tools("zenoh", self.latest.iter().map(Arc::clone).collect())
    }

    /// `set` as the run's change source, after the scene's own schedule (`then`), if any.
    /// Once only: the requests have one consumer.
    pub fn changes(&mut self, then: Option<Box<dyn ChangeSource>>) -> Option<ZenohChanges> {
        Some(ZenohChanges {
            rx: self.sets.take()?,
            schedule: then,
        })
    }

    /// The run's sink seen through the bridge: `inner` first, then the topics. `joints`:
    /// the joint names, in state order.
    pub fn sink<'a>(&self, inner: &'a mut dyn Sink, joints: Vec<String>) -> ZenohSink<'a> {
        ZenohSink {
            inner,
            out: Arc::clone(&self.out),
            joints,
            state: None,
        }
    }

    /// Publishes an operating state now (the end of a run).
    pub fn publish_state(&self, state: &str, reason: &str) {
        self.out.put(
            &self.out.operating_state,
            &json!({"state": state, "reason": reason}),
        );
    }

    /// Closes the session, after a moment for what is queued to leave.
    pub fn close(self) {
        std::thread::sleep(std::time::Duration::from_millis(100));
        let Bridge {
            session,
            _subscribers,
            out,
            ..
        } = self;
        drop(_subscribers);
        drop(out);
        let _ = session.close().wait();
    }
}

/// `servo_cv` as an input source: `poll` reads the latest-value cell.
pub type ZenohInput = fulcrum_input::LatestSource;

/// `set` as a change source (after the scene's schedule). The answers go out on
/// `events` from the telemetry loop (the sink), not from the optimizer loop.
pub struct ZenohChanges {
    rx: Receiver<ChangeRequest>,
    schedule: Option<Box<dyn ChangeSource>>,
}

impl ChangeSource for ZenohChanges {
    fn poll(&mut self, t: f64) -> Option<ChangeRequest> {
        if let Some(s) = self.schedule.as_mut() {
            if let Some(r) = s.poll(t) {
                return Some(r);
            }
        }
        self.rx.try_recv().ok()
    }
    fn answer(&mut self, event: &ChangeEvent) {
        if let Some(s) = self.schedule.as_mut() {
            s.answer(event);
        }
    }
}

/// Row-major 3×3 as rows.
fn rows3(r: &[f64; 9]) -> [[f64; 3]; 3] {
    [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]]
}

/// The run's sink, then the topics.
pub struct ZenohSink<'a> {
    inner: &'a mut dyn Sink,
    out: Arc<Outlets>,
    joints: Vec<String>,
    state: Option<OperatingState>,
}

impl Sink for ZenohSink<'_> {
    fn record(&mut self, r: &Record) {
        self.inner.record(r);
        let n = self.joints.len();
        // JSON has no NaN: a measured pose that forward kinematics could not give is
        // published as null.
        let num = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        self.out.put(
            &self.out.measured_cp,
            &json!({
                "t": r.t,
                "tick": r.tick,
                "position": r.gripper_meas.map(num),
                "rotation": rows3(&r.rotation_meas).map(|row| row.map(num)),
            }),
        );
        for (p, pose) in self.out.tool_cp.iter().zip(&r.tool_poses) {
            let mut rotation = [0.0; 9];
            rotation.copy_from_slice(&pose[3..]);
            self.out.put(
                p,
                &json!({
                    "t": r.t,
                    "tick": r.tick,
                    "position": [num(pose[0]), num(pose[1]), num(pose[2])],
                    "rotation": rows3(&rotation).map(|row| row.map(num)),
                }),
            );
        }
        self.out.put(
            &self.out.measured_js,
            &json!({
                "t": r.t,
                "tick": r.tick,
                "name": self.joints,
                "position": r.measured[..n].iter().map(|&x| num(x)).collect::<Vec<_>>(),
            }),
        );
        // On change, and once a second for a console that joins a run already going.
        if self.state != Some(r.state) || r.tick.is_multiple_of(STATE_EVERY) {
            self.state = Some(r.state);
            let reason = match r.state {
                OperatingState::Enabled => "running".to_string(),
                OperatingState::Disabled => "drives off".to_string(),
                OperatingState::Fault => format!("FAULT at t = {} s (tick {})", r.t, r.tick),
            };
            self.out.put(
                &self.out.operating_state,
                &json!({"state": r.state.name(), "reason": reason, "t": r.t}),
            );
        }
    }
    fn flush(&mut self) {
        self.inner.flush();
    }
    fn error(&self) -> Option<String> {
        self.inner.error()
    }
    fn event(&mut self, e: &ChangeEvent) {
        self.inner.event(e);
        self.out.put(&self.out.events, &event_json(e));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn servo_cv_reads_the_crtk_form_and_refuses_what_it_cannot_read() {
        let (who, c) = parse_servo_cv(
            br#"{"console": "m", "linear": [0.001, 0, 0], "angular": [0, 0, 0.5], "frame": "tool", "clutch": true}"#,
            CommandFrame::World,
        )
        .unwrap();
        assert_eq!(who, "m");
        assert_eq!(c.twist, [0.001, 0.0, 0.0, 0.0, 0.0, 0.5]);
        assert_eq!(c.frame, CommandFrame::Tool);
        assert!(c.clutch && c.deadman);
        let (_, d) = parse_servo_cv(
            br#"{"console": "m", "linear": [0,0,0], "angular": [0,0,0]}"#,
            CommandFrame::Camera,
        )
        .unwrap();
        assert_eq!(d.frame, CommandFrame::Camera);
        for bad in [
            &b"not json"[..],
            br#"[1,2,3]"#,
            br#"{"console": "m", "linear": [0,0], "angular": [0,0,0]}"#,
            br#"{"console": "m", "linear": [0,0,"x"], "angular": [0,0,0]}"#,
            br#"{"console": "m", "linear": [0,0,0], "angular": [0,0,0], "frame": "base"}"#,
            br#"{"console": "m", "linear": [0,0,0], "angular": [0,0,0], "speed": 3}"#,
            br#"{"console": "m", "linear": [0,0,0], "angular": [0,0,0], "clutch": 1}"#,
            br#"{"console": "", "linear": [0,0,0], "angular": [0,0,0]}"#,
        ] {
            assert!(parse_servo_cv(bad, CommandFrame::World).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn set_values_become_the_scene_syntax() {
        let r = parse_set(br#"{"task": "suture", "parameter": "epsilon", "value": "2e-4 mm"}"#)
            .unwrap();
        assert_eq!(r.task, "suture");
        assert_eq!(r.parameter, "epsilon");
        assert_eq!(r.value, "\"2e-4 mm\"");
        let n = parse_set(br#"{"task": "a", "parameter": "b", "value": 2.5}"#).unwrap();
        assert_eq!(n.value, "2.5");
        let a =
            parse_set(br#"{"task": "a", "parameter": "b", "value": ["1 mm", "2 mm", 0]}"#).unwrap();
        assert_eq!(a.value, r#"["1 mm","2 mm",0]"#);
        for bad in [
            &br#"{"task": "a", "parameter": "b"}"#[..],
            br#"{"task": "a", "parameter": "b", "value": {"x": 1}}"#,
            br#"{"task": "a", "parameter": "b", "value": null}"#,
            br#"{"task": 1, "parameter": "b", "value": 1}"#,
            br#"{"task": "a", "parameter": "b", "value": 1, "when": 3}"#,
            b"{",
        ] {
            assert!(
                parse_set(bad).is_err(),
                "{:?}",
                String::from_utf8_lossy(bad)
            );
        }
    }

    #[test]
    fn the_first_console_holds_and_an_idle_one_hands_over() {
        let mut h = Holder::default();
        assert!(h.command("a", false, 0.0).is_ok());
        assert_eq!(h.console(), Some("a"));
        // B is refused, told at its first refusal and every TELL_EVERY-th.
        let (why, tell) = h.command("b", false, 0.01).unwrap_err();
        assert!(why.contains("console `a` holds the robot") && tell);
        for k in 2..=TELL_EVERY {
            let (_, tell) = h.command("b", false, 0.01).unwrap_err();
            assert_eq!(tell, k == TELL_EVERY, "{k}");
        }
        // A commands: B may not take; A silent past the time-out: B may.
        assert!(h.command("a", false, 1.0).is_ok());
        assert!(h
            .take("b", 1.1, 0.25)
            .unwrap_err()
            .contains("is commanding"));
        assert_eq!(h.take("b", 1.3, 0.25).unwrap(), Some("a".to_string()));
        assert!(h.command("b", false, 1.31).is_ok());
        assert!(h.command("a", false, 1.32).is_err());
        // An open clutch is idle at once.
        assert!(h.command("b", true, 2.0).is_ok());
        assert_eq!(h.take("a", 2.0, 0.25).unwrap(), Some("b".to_string()));
    }

    #[test]
    fn refusals_counted_by_name_stay_bounded() {
        let mut h = Holder::default();
        h.command("a", false, 0.0).unwrap();
        for k in 0..10_000 {
            let _ = h.command(&format!("x{k}"), false, 0.0);
        }
        assert!(h.refused.len() <= Holder::TOLD);
    }

    #[test]
    fn messages_are_bounded_and_named() {
        let big = format!(
            "{{\"console\": \"a\", \"linear\": [0,0,0], \"angular\": [0,0,0], \"x\": \"{}\"}}",
            "y".repeat(MAX_COMMAND_BYTES)
        );
        assert!(parse_servo_cv(big.as_bytes(), CommandFrame::World)
            .unwrap_err()
            .contains("over 1024"));
        let unnamed = br#"{"linear": [0,0,0], "angular": [0,0,0]}"#;
        assert!(parse_servo_cv(unnamed, CommandFrame::World)
            .unwrap_err()
            .contains("`console` must name"));
        let set = format!(
            "{{\"task\": \"t\", \"parameter\": \"p\", \"value\": [{}]}}",
            vec!["1"; MAX_SET_BYTES].join(",")
        );
        assert!(parse_set(set.as_bytes())
            .unwrap_err()
            .contains("over 16384"));
    }
}
