//! A console on another process drives a run over Zenoh (docs/teleop.md "A console over
//! Zenoh"): the Python console of framework/zenoh/examples/console.py, with the
//! `eclipse-zenoh` package from PyPI (not this repository's code), talks to
//! `fulcrum-zenoh run` on loopback (`tcp/127.0.0.1:PORT`, multicast and gossip scouting
//! off on both sides). The console measures; these tests hold the tolerances.
//!
//! Needs `python3 -m pip install eclipse-zenoh==1.10.2` (.ci/run installs it): without it
//! the tests fail and say so.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use fulcrum_tests::{build_dir, repo_root, run_fulcrum, temp_dir, write_scene};
use serde_json::Value;

fn zenoh_bin() -> PathBuf {
    build_dir().join(format!("fulcrum-zenoh{}", std::env::consts::EXE_SUFFIX))
}

fn console_script() -> PathBuf {
    repo_root().join("framework/zenoh/examples/console.py")
}

/// The tests' Python (its venv has eclipse-zenoh, `fulcrum_tests::python`) and the bridge.
fn require_python_zenoh() {
    let ok = Command::new(fulcrum_tests::python::python())
        .args(["-c", "import zenoh"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "the tests' Python has no eclipse-zenoh (tests/python/requirements.txt)"
    );
    assert!(
        zenoh_bin().exists(),
        "{} is missing: cargo build --workspace builds it",
        zenoh_bin().display()
    );
}

/// A loopback port nothing listens on now, below the kernel's ephemeral range (32768 and
/// up here): a port from `bind(0)` is ephemeral, and between the probe and the bridge's
/// own bind a console's outgoing connection could be given it (seen once: the bridge never
/// came up). Below the range only an explicit bind takes a port; each test binary starts
/// at its own offset and walks on.
fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU16, Ordering};
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let base = 20_000 + (std::process::id() % 500) as u16 * 20;
    loop {
        let port = base + NEXT.fetch_add(1, Ordering::Relaxed) % 2_000;
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return port;
        }
    }
}

/// A `fulcrum-zenoh run`, up once its bridge said where it listens.
struct BridgedRun {
    child: Child,
    stderr: mpsc::Receiver<String>,
    /// The bridge's line saying its topics.
    banner: String,
}

impl BridgedRun {
    fn start(scene: &Path, port: u16, out: &Path, duration: &str) -> Self {
        let mut child = Command::new(zenoh_bin())
            .arg("run")
            .arg(scene)
            .arg("--listen")
            .arg(format!("tcp/127.0.0.1:{port}"))
            .arg("--out")
            .arg(out)
            .args(["--no-plots", "--duration", duration])
            .current_dir(repo_root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("fulcrum-zenoh");
        let (tx, rx) = mpsc::channel();
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let mut seen = Vec::new();
        let banner = loop {
            match rx.recv_timeout(Duration::from_secs(60)) {
                Ok(l) if l.starts_with("zenoh: fulcrum/") => break l,
                Ok(l) => seen.push(l),
                Err(_) => panic!("the bridge never came up: {seen:?}"),
            }
        };
        BridgedRun {
            child,
            stderr: rx,
            banner,
        }
    }

    fn interrupt(&self) {
        let ok = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -INT");
    }

    /// Exit code, stdout, stderr.
    fn wait(mut self) -> (i32, String, String) {
        let mut stdout = String::new();
        use std::io::Read;
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut stdout)
            .unwrap();
        let code = self.child.wait().unwrap().code().unwrap_or(-1);
        let stderr: Vec<String> = self.stderr.try_iter().collect();
        (code, stdout, stderr.join("\n"))
    }
}

/// Runs the console's checks against `run`; stops the run (SIGINT) when the checks are
/// done if `interrupt`, and returns the console's measurements.
fn console(run: &BridgedRun, port: u16, scene: &str, check: &str, interrupt: bool) -> Value {
    let mut c = Command::new(fulcrum_tests::python::python())
        .arg(console_script())
        .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
        .args(["--scene", scene, "--check", check, "--timeout", "0.25"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut last = String::new();
    let mut lines = BufReader::new(c.stdout.take().unwrap()).lines();
    for line in lines.by_ref().map_while(Result::ok) {
        if line == "checks done" {
            if interrupt {
                run.interrupt();
            }
        } else if !line.trim().is_empty() {
            last = line;
        }
    }
    let status = c.wait().unwrap();
    let mut err = String::new();
    use std::io::Read;
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "the console failed: {err}\n{last}");
    serde_json::from_str(&last).unwrap_or_else(|e| panic!("{e}: {last}\n{err}"))
}

fn norm(v: &Value) -> f64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().powi(2))
        .sum::<f64>()
        .sqrt()
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// tasks/teleop_slu_zenoh.toml driven by the console: telemetry at the optimizer rate,
/// a 2 s twist moves the gripper the commanded 2 mm, a change applied and three refused,
/// silence holds, and the run's end reaches the console.
#[test]
fn a_console_over_zenoh_drives_the_gripper_changes_a_parameter_and_silence_holds() {
    require_python_zenoh();
    let port = free_port();
    let out = temp_dir("zenoh_teleop").join("out");
    let run = BridgedRun::start(
        &repo_root().join("tasks/teleop_slu_zenoh.toml"),
        port,
        &out,
        "120s",
    );
    let r = console(&run, port, "teleop_slu_zenoh", "teleop", true);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(
        code, 130,
        "SIGINT ends the run with 130\n{stdout}\n{stderr}"
    );

    // measured_cp at the optimizer rate: every tick of a wall-clock second, none missing
    // (ticks are 10 ms: about 100; the loop keeps absolute deadlines).
    let rate = &r["rate"];
    assert_eq!(rate["missing_ticks"], 0, "{rate}");
    let n = rate["messages"].as_u64().unwrap();
    assert!((90..=110).contains(&n), "{n} measured_cp in 1 s: {rate}");
    assert_eq!(r["measured_js"]["n"], 8, "{}", r["measured_js"]);

    // 1 mm/s along -y for 2 s: 2 mm. The command is in force from its first arrival to
    // the first zero's, each sampled at a 10 ms tick, on a Python timer: 5 % (0.1 mm,
    // 50 ms of jitter) is the tolerance; off-axis motion below 2 % of it.
    let moved: Vec<f64> = r["twist"]["moved"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (moved[1] + 2e-3).abs() < 1e-4,
        "the gripper moved {moved:?} m for [0, -2e-3, 0]"
    );
    assert!(
        moved[0].abs() < 4e-5 && moved[2].abs() < 4e-5,
        "off axis: {moved:?}"
    );

    // Live changes: applied with its tick; refused ones say why and change nothing.
    let good = &r["set_good"];
    assert_eq!(good["applied"], true, "{good}");
    assert!(good["tick"].as_u64().unwrap() > 0, "{good}");
    for (k, why) in [
        ("set_bad_unit", "kg"),
        ("set_bad_task", "no task `no_such_task`"),
        ("set_unreadable", "not JSON"),
    ] {
        let e = &r[k];
        assert_eq!(e["applied"], false, "{k}: {e}");
        let reason = e["reason"].as_str().unwrap_or("");
        assert!(
            reason.contains(why),
            "{k}: the reason `{reason}` does not say `{why}`"
        );
    }

    // Silence: moving at 1 mm/s when the console goes quiet, the gripper goes on for at
    // most the 250 ms time-out (plus 100 ms of latency), then holds exactly.
    let s = &r["silence"];
    assert!(norm(&s["during_timeout"]) < 3.5e-4, "{s}");
    assert!(
        norm(&s["after"]) < 1e-9,
        "the gripper moved in silence: {s}"
    );

    // The run's end reaches the console: ENABLED at the start, DISABLED last.
    let states = r["states"].as_array().unwrap();
    assert_eq!(states[0]["state"], "ENABLED", "{states:?}");
    assert_eq!(
        r["final_state"]["state"], "DISABLED",
        "{}",
        r["final_state"]
    );
    assert_eq!(r["final_state"]["reason"], "run ended: signal");

    // The run's own record agrees.
    let sm = summary(&out);
    assert_eq!(sm["ended"], "signal");
    assert_eq!(sm["mode"], "realtime");
    assert_eq!(sm["input"]["source"], "zenoh", "{}", sm["input"]);
    assert!(
        sm["input"]["ticks"]["silent"].as_u64().unwrap() > 50,
        "{}",
        sm["input"]
    );
    assert_eq!(sm["changes"]["applied"], 1, "{}", sm["changes"]);
    // The unreadable one never reached the run: the bridge answered it.
    assert_eq!(sm["changes"]["refused"], 2, "{}", sm["changes"]);
    assert!(
        stdout.contains("zenoh fulcrum/teleop_slu_zenoh: servo_cv"),
        "{stdout}"
    );
    let log = fulcrum_log::read(&out.join("run.mcap")).unwrap();
    assert!(!log.truncated, "the log was not closed");

    // The console's session replays from the log, in lockstep, without the network: the
    // commands at the ticks they arrived. The silence time-out is judged again on the
    // virtual clock (the session's ticks were late by microseconds), which may move the
    // hold by a tick: 1 mm/s × 10 ms = 10 µm; the end points agree within 20 µm.
    let dir = out.parent().unwrap();
    let text = std::fs::read_to_string(repo_root().join("tasks/teleop_slu_zenoh.toml"))
        .unwrap()
        .replace(
            "source = \"zenoh\"",
            "source = \"recorded\"\nfile = \"out/run.mcap\"",
        )
        .replace("[zenoh]\nlisten = [\"tcp/127.0.0.1:7447\"]", "");
    let replay = write_scene(dir, "replay.toml", &text);
    let ticks = sm["ticks"].as_u64().unwrap();
    let duration = format!("{}s", ticks as f64 * 0.01);
    let again: Value = serde_json::from_str(&fulcrum_tests::run_scene(
        &replay,
        &dir.join("replayed"),
        &["--no-plots", "--duration", &duration],
    ))
    .unwrap();
    assert_eq!(
        again["input"]["commands"], sm["input"]["commands"],
        "{}",
        again["input"]
    );
    let end =
        |csv: &str| ["gx", "gy", "gz"].map(|c| *fulcrum_tests::csv_column(csv, c).last().unwrap());
    let a = end(&std::fs::read_to_string(out.join("trajectory.csv")).unwrap());
    let b = end(&std::fs::read_to_string(dir.join("replayed/trajectory.csv")).unwrap());
    let gap = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    println!("replay: the lockstep replay ends {gap:e} m from the console's session");
    assert!(
        gap < 2e-5,
        "the replay ends {gap} m from the session: {a:?} vs {b:?}"
    );
}

/// The paper's suturing scene, watched and retuned from a console: no `[zenoh]` table, the
/// endpoint on the command line; the suture's epsilon changed live, two bad values refused;
/// the run completes its 10 s and the console is told.
#[test]
fn a_console_changes_the_suture_epsilon_of_a_watched_run() {
    require_python_zenoh();
    let port = free_port();
    let out = temp_dir("zenoh_suture").join("out");
    let run = BridgedRun::start(
        &repo_root().join("tasks/suture_slu.toml"),
        port,
        &out,
        "10s",
    );
    let r = console(&run, port, "suture_slu", "set-epsilon", false);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert_eq!(r["final_state"]["reason"], "run ended: completed", "{r}");
    assert_eq!(r["set_good"]["applied"], true, "{}", r["set_good"]);
    let applied = r["set_good"]["result"].as_str().unwrap_or("");
    let si: f64 = applied
        .strip_suffix(" m")
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("epsilon as applied, in m: `{applied}`"));
    assert!((si - 2e-7).abs() < 1e-18, "2e-4 mm is 2e-7 m, applied {si}");
    for k in ["set_bad_unit", "set_bad_range"] {
        assert_eq!(r[k]["applied"], false, "{k}: {}", r[k]);
    }
    let sm = summary(&out);
    assert_eq!(sm["changes"]["applied"], 1, "{}", sm["changes"]);
    assert_eq!(sm["changes"]["refused"], 2, "{}", sm["changes"]);
    assert!(sm["input"].is_null(), "no operator input: {}", sm["input"]);
    assert_eq!(sm["ended"], "completed");
}

/// A run that FAULTs with a console watching: a scheduled change moves one plane fixture
/// past another (a legal value, an infeasible scene), three ticks fail, the run stops;
/// the console sees FAULT with its reason (the conflicting tasks named), then
/// `run ended: fault`; exit 3.
#[test]
fn a_fault_reaches_the_console_with_its_reason() {
    require_python_zenoh();
    let port = free_port();
    let dir = temp_dir("zenoh_fault");
    let text = std::fs::read_to_string(repo_root().join("tasks/teleop_slu_zenoh.toml")).unwrap()
        + r#"
[[task]]
name = "beyond"
plugin = "virtual_fixture"
parameters = { shape = "plane", origin = ["-1000 mm", "0 mm", "0 mm"], normal = [1, 0, 0] }

[[task]]
name = "below"
plugin = "virtual_fixture"
parameters = { shape = "plane", origin = ["1000 mm", "0 mm", "0 mm"], normal = [-1, 0, 0] }

[[change]]
at = "4 s"
task = "below"
parameter = "origin"
value = ["-2000 mm", "0 mm", "0 mm"]
"#;
    let scene = write_scene(&dir, "fault.toml", &text);
    let out = dir.join("out");
    let run = BridgedRun::start(&scene, port, &out, "60s");
    let r = console(&run, port, "teleop_slu_zenoh", "watch", false);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(code, 3, "a FAULT exits 3\n{stdout}\n{stderr}");
    let states: Vec<&Value> = r["states"].as_array().unwrap().iter().collect();
    // The tick after the fault says FAULT at once; the stop then sends the fault itself.
    let first = states
        .iter()
        .find(|s| s["state"] == "FAULT")
        .unwrap_or_else(|| panic!("no FAULT reached the console: {states:?}"));
    assert!(first["t"].as_f64().unwrap() >= 4.0, "{first}");
    let fault = states
        .iter()
        .find(|s| {
            s["state"] == "FAULT" && s["reason"].as_str().unwrap_or("").contains("conflicting")
        })
        .unwrap_or_else(|| panic!("no FAULT with its reason reached the console: {states:?}"));
    // The conflict named is the planes': both, or the one that cannot be met with the
    // joints' rate bounds at the tick the QP failed (in real time that tick, and so the
    // smallest conflicting set the analysis finds, varies from run to run: 1 run in 4 under
    // a parallel test load named `beyond` alone).
    let reason = fault["reason"].as_str().unwrap();
    let named: Vec<&str> = reason
        .split("conflicting tasks: ")
        .nth(1)
        .unwrap_or_else(|| panic!("no conflicting tasks named: {fault}"))
        .trim_end_matches(')')
        .split(", ")
        .collect();
    assert!(
        !named.is_empty() && named.iter().all(|t| ["beyond", "below"].contains(t)),
        "{fault}"
    );
    assert_eq!(r["final_state"]["reason"], "run ended: fault", "{r}");
    assert_eq!(summary(&out)["ended"], "fault");
}

/// What cannot run is refused before anything is taken: `fulcrum run` of a Zenoh scene
/// points at `fulcrum-zenoh`; a bad endpoint, in the scene (file:line:col) or on the
/// command line, is named; a port already taken leaves no output folder.
#[test]
fn zenoh_scenes_and_endpoints_that_cannot_run_are_refused_with_where() {
    let scene = repo_root().join("tasks/teleop_slu_zenoh.toml");
    let (code, _, err) = run_fulcrum(["run".as_ref(), scene.as_os_str(), "--no-plots".as_ref()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("fulcrum-zenoh run"), "{err}");

    let dir = temp_dir("zenoh_refused");
    let text = std::fs::read_to_string(&scene).unwrap().replace(
        "listen = [\"tcp/127.0.0.1:7447\"]",
        "listen = [\"udp/127.0.0.1:7447\"]",
    );
    let bad = write_scene(&dir, "bad_endpoint.toml", &text);
    let (code, _, err) = run_fulcrum(["check".as_ref(), bad.as_os_str()]);
    assert_eq!(code, 2, "{err}");
    let line = text
        .lines()
        .position(|l| l.contains("udp/"))
        .map(|i| i + 1)
        .unwrap();
    assert!(
        err.contains(&format!("bad_endpoint.toml:{line}:")) && err.contains("only `tcp/HOST:PORT`"),
        "{err}"
    );

    assert!(
        zenoh_bin().exists(),
        "cargo build --workspace builds fulcrum-zenoh"
    );
    let o = Command::new(zenoh_bin())
        .args([
            "run",
            "tasks/teleop_slu_zenoh.toml",
            "--listen",
            "tcp/127.0.0.1:http",
        ])
        .current_dir(repo_root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("port `http`"), "{err}");

    // A port another program holds: refused, and nothing written.
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port();
    let out = dir.join("busy_out");
    let o = Command::new(zenoh_bin())
        .arg("run")
        .arg(&scene)
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{port}"))
        .arg("--out")
        .arg(&out)
        .current_dir(repo_root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("zenoh: cannot open a session"), "{err}");
    assert!(!out.exists(), "a refused run took its output folder");
    drop(held);
}

/// Issue 18 item 14: one console holds the robot. Console A commands first; B streams
/// the opposite twist at the same time and is refused (told on `events`), so the gripper
/// moves as A alone commands (+1 mm in x over 1 s, not the ~0 of the two interleaved); a
/// `take` from B while A commands is refused; once A is silent past the time-out, B's
/// `take` is granted and B drives the robot.
#[test]
fn a_second_console_is_refused_until_it_takes_the_robot_from_an_idle_one() {
    require_python_zenoh();
    let port = free_port();
    let out = temp_dir("zenoh_two").join("out");
    let run = BridgedRun::start(
        &repo_root().join("tasks/teleop_slu_zenoh.toml"),
        port,
        &out,
        "120s",
    );
    let r = console(&run, port, "teleop_slu_zenoh", "two-consoles", true);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(code, 130, "{stdout}\n{stderr}");
    let moved: Vec<f64> = r["both"]["moved"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    // A's 1 mm/s for 1 s, within the 10 % a Python timer and 10 ms ticks allow.
    assert!(
        (moved[0] - 1e-3).abs() < 1e-4,
        "moved {moved:?} m: B's twist got through"
    );
    let refusals = r["b_refusals"].as_array().unwrap();
    assert!(!refusals.is_empty(), "B was not told it is refused: {r}");
    assert!(
        refusals[0]["reason"]
            .as_str()
            .unwrap()
            .contains("holds the robot"),
        "{}",
        refusals[0]
    );
    assert_eq!(r["take_while_commanding"]["granted"], false, "{r}");
    assert_eq!(r["take_when_idle"]["granted"], true, "{r}");
    let after: Vec<f64> = r["after_take"]["moved"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        (after[1] - 1e-3).abs() < 1e-4,
        "B moved {after:?} m after its take"
    );
}

/// Issue 18 item 15: messages are bounded before they are read. A 10 MB `set`, a 6 MB
/// array and a 1 MB `servo_cv` leave the bridge's memory where it was (they used to raise
/// it from 20 to 148 MB, and it stayed); a `set` just over the bridge's own bound is
/// refused, saying so; a normal `set` after them is applied.
#[test]
fn large_messages_cost_the_bridge_nothing() {
    require_python_zenoh();
    let port = free_port();
    let out = temp_dir("zenoh_big").join("out");
    let run = BridgedRun::start(
        &repo_root().join("tasks/teleop_slu_zenoh.toml"),
        port,
        &out,
        "120s",
    );
    let r = console(&run, port, "teleop_slu_zenoh", "big-messages", true);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(code, 130, "{stdout}\n{stderr}");
    assert_eq!(r["over_bound"]["applied"], false, "{r}");
    assert!(
        r["over_bound"]["reason"]
            .as_str()
            .unwrap()
            .contains("over 16384"),
        "{r}"
    );
    assert_eq!(r["after"]["applied"], true, "{r}");
    let rss = summary(&out)["peak_rss_bytes"].as_u64().unwrap();
    // Against the same bridge driven by the ordinary console session, in this test: the
    // large messages may add at most 16 MB (they added 128 MB before the bound). An
    // absolute bound (60 MB) failed on a bridge that had grown 0.1 MB on its own.
    let port = free_port();
    let out = temp_dir("zenoh_big_baseline").join("out");
    let base_run = BridgedRun::start(
        &repo_root().join("tasks/teleop_slu_zenoh.toml"),
        port,
        &out,
        "120s",
    );
    console(&base_run, port, "teleop_slu_zenoh", "teleop", true);
    let (code, stdout, stderr) = base_run.wait();
    assert_eq!(code, 130, "{stdout}\n{stderr}");
    let base = summary(&out)["peak_rss_bytes"].as_u64().unwrap();
    assert!(
        rss < base + 16_000_000,
        "peak RSS {rss} bytes after the large messages, {base} without them"
    );
}

/// Issue 20 item 5: a scene of two tools over Zenoh (tasks/two_slu_two_operators.toml with
/// its `[input]` from the console): each tool has its own `servo_cv` and `measured_cp`
/// under `fulcrum/<scene>/<tool>/`, held by its own console. The right console's 2 mm/s
/// along -x for 1 s moves the right tool 2 mm (within the 10 % a Python timer and 10 ms
/// ticks allow) and the left one not at all (its stream is silent: it holds); then the left
/// console's 1 mm/s along +y moves only the left tool.
#[test]
fn two_consoles_drive_two_tools_each_on_its_own_topics() {
    require_python_zenoh();
    let port = free_port();
    let dir = temp_dir("zenoh_two_tools");
    let text = std::fs::read_to_string(repo_root().join("tasks/two_slu_two_operators.toml"))
        .unwrap()
        .replace(
            "source = \"recorded\"\nfile = \"recordings/two_operators.csv\"",
            "source = \"zenoh\"",
        )
        .replace("timeout = \"100 ms\"", "timeout = \"250 ms\"")
        + "\n[zenoh]\nlisten = [\"tcp/127.0.0.1:7447\"]\n";
    assert!(text.contains("source = \"zenoh\""));
    let scene = write_scene(&dir, "two_tools_zenoh.toml", &text);
    let out = dir.join("out");
    let run = BridgedRun::start(&scene, port, &out, "120s");
    let banner = run.banner.clone();
    for topic in ["slu_l/servo_cv", "slu_r/servo_cv", "slu_r/measured_cp"] {
        assert!(
            banner.contains(&format!("fulcrum/two_slu_two_operators/{topic}")),
            "the bridge did not say {topic}: {banner}"
        );
    }
    let r = console(&run, port, "two_slu_two_operators", "two-tools", true);
    let (code, stdout, stderr) = run.wait();
    assert_eq!(code, 130, "{stdout}\n{stderr}");
    let v = |k: &str, tool: &str| -> Vec<f64> {
        r[k][tool]
            .as_array()
            .unwrap_or_else(|| panic!("{r}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let norm3 = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
    let right = v("right_drives", "right");
    assert!(
        (right[0] + 2e-3).abs() < 2e-4,
        "the right tool moved {right:?} m"
    );
    let left_still = v("right_drives", "left");
    assert!(
        norm3(&left_still) < 1e-6,
        "the left tool moved {left_still:?} m"
    );
    let left = v("left_drives", "left");
    assert!(
        (left[1] - 1e-3).abs() < 1e-4,
        "the left tool moved {left:?} m"
    );
    let right_still = v("left_drives", "right");
    assert!(
        norm3(&right_still) < 1e-6,
        "the right tool moved {right_still:?} m"
    );
    let s = summary(&out);
    assert_eq!(s["input"]["tools"]["slu_r"]["refused"], 0, "{}", s["input"]);
    assert!(
        s["input"]["tools"]["slu_l"]["commands"].as_u64().unwrap() >= 50,
        "{}",
        s["input"]
    );
}
