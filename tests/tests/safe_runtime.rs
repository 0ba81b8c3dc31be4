//! Issue 10 against the emulated Dynamixel bus (tests/dxl-emulator): every way a run ends
//! goes through the controlled stop (zero motion, torque off on every servo, logs flushed,
//! summary with `ended`) and exits with its documented code; hardware is never driven by
//! the virtual clock; the port is taken exclusively; the silence watchdog counts seconds.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{OnceLock, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

use fulcrum_dxl_emulator::{Emulator, EmulatorHandle, ServoConfig};
use fulcrum_tests::realtime::{
    assert_every_tick_logged, is_timing_fault, measure_jitter, run_sized, with_default_timeouts,
    Jitter, Timeouts,
};
use fulcrum_tests::{fulcrum_bin, repo_root, temp_dir, wait_for_bytes};
use serde_json::Value;

/// Eight emulated servos at the scene's start (θL at 45°) and the Dynamixel scene pointed
/// at them, edited by `edit`, in a fresh folder. The servo's time-outs the edit leaves at
/// the scene's values are sized from this machine's jitter (`fulcrum_tests::realtime`):
/// every watchdog stays on, none trips for a stall the machine itself makes.
fn bus_and_scene(name: &str, edit: impl Fn(String) -> String) -> (EmulatorHandle, PathBuf) {
    bus_and_scene_with(name, edit, jitter().timeouts())
}

/// As [`bus_and_scene`] with the time-outs given.
fn bus_and_scene_with(
    name: &str,
    edit: impl Fn(String) -> String,
    timeouts: Timeouts,
) -> (EmulatorHandle, PathBuf) {
    let servos: Vec<ServoConfig> = (1..=8u8)
        .map(|id| ServoConfig::xl430(id).position(if id == 7 { 2560 } else { 2048 }))
        .collect();
    bus_and_scene_of(
        name,
        ("suture_slu_dynamixel", "dxl.toml"),
        servos,
        edit,
        timeouts,
    )
}

/// `servos` on a fresh emulated bus and the scene `tasks/SCENE.toml` pointed at it, edited
/// by `edit`, with the servo's time-outs the edit leaves at the scene's values set to
/// `timeouts`, written as `file` in a fresh folder.
fn bus_and_scene_of(
    name: &str,
    (scene, file): (&str, &str),
    servos: Vec<ServoConfig>,
    edit: impl Fn(String) -> String,
    timeouts: Timeouts,
) -> (EmulatorHandle, PathBuf) {
    let (bus, port) = Emulator::spawn(servos).expect("emulated bus on a pty");
    let text = std::fs::read_to_string(repo_root().join(format!("tasks/{scene}.toml")))
        .unwrap()
        .replace("/dev/ttyUSB0", &port.display().to_string());
    let dir = temp_dir(name);
    let path = dir.join(file);
    std::fs::write(&path, with_default_timeouts(&edit(text), timeouts)).unwrap();
    (bus, path)
}

/// The machine's two cores, shared by this binary's tests, which run in parallel: the
/// tests whose watchdog counts a few cycles in a row take them [`alone`] (another run's
/// servo beside theirs stalls five cycles before their bus goes silent, measured: three
/// attempts in a row failed so), every other test takes them [`beside_others`].
static MACHINE: RwLock<()> = RwLock::new(());

fn alone() -> RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|e| e.into_inner())
}

fn beside_others() -> RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|e| e.into_inner())
}

/// This machine's jitter, probed once per test binary.
fn jitter() -> Jitter {
    static J: OnceLock<Jitter> = OnceLock::new();
    *J.get_or_init(|| measure_jitter(Duration::from_millis(500)))
}

fn spawn_run(scene: &Path, out: &Path, duration: &str, extra: &[&str]) -> Child {
    Command::new(fulcrum_bin())
        .args(["run", "--no-plots", "--duration", duration, "--out"])
        .arg(out)
        .args(extra)
        .arg(scene)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn fulcrum")
}

/// Waits for the child, at most `limit`; (exit code, stdout + stderr, wall time).
fn finish(mut child: Child, limit: Duration) -> (Option<i32>, String, Duration) {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let o = child.wait_with_output().unwrap();
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            return (status.code(), text, t0.elapsed());
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "the run did not end within {limit:?}:\n{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn summary(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("summary.json"))
        .unwrap_or_else(|e| panic!("no summary.json in {}: {e}", out.display()));
    serde_json::from_str(&text).unwrap()
}

fn all_torque(bus: &EmulatorHandle, on: bool) -> bool {
    (1..=8).all(|id| bus.torque_enabled(id) == Some(on))
}

fn kill(child: &Child, signal: &str) {
    let ok = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {signal} failed");
}

/// Runs `scene` (30 s), waits for the servos' torque (at most `enable_within`) and `settle`
/// more, then makes every servo of `bus` silent and waits for the run's end (at most
/// `limit`): its folder, exit code, output and the wall time from the silence to its end.
fn run_into_silence(
    bus: &EmulatorHandle,
    scene: &Path,
    enable_within: Duration,
    settle: Duration,
    limit: Duration,
) -> (PathBuf, Option<i32>, String, Duration) {
    let out = scene.parent().unwrap().join("run");
    let child = spawn_run(scene, &out, "30s", &[]);
    assert!(bus.wait_until(enable_within, |b| all_torque(b, true)));
    std::thread::sleep(settle);
    for id in 1..=8 {
        bus.set_silent(id, true);
    }
    let (c, text, took) = finish(child, limit);
    (out, c, text, took)
}

/// Every signal that would end the process, sent during a run (SIGINT twice: a second
/// Ctrl-C during the stop must not skip it): torque off on every servo, read back from
/// the emulator; `ended: signal` naming it; exit code 128 + the signal's number; the rows
/// up to the stop are on disk. (SIGPIPE here is another process's `kill -PIPE`; the
/// kernel's SIGPIPE on a closed stdout is `a_closed_stdout_never_ends_a_run`.)
#[test]
fn every_stop_signal_stops_a_dynamixel_run_with_torque_off_and_its_exit_code() {
    let _machine = beside_others();
    for (signal, number, twice) in [
        ("INT", libc::SIGINT, true),
        ("TERM", libc::SIGTERM, false),
        ("HUP", libc::SIGHUP, false),
        ("QUIT", libc::SIGQUIT, false),
        ("USR1", libc::SIGUSR1, false),
        ("USR2", libc::SIGUSR2, false),
        ("PIPE", libc::SIGPIPE, false),
        ("ALRM", libc::SIGALRM, false),
        ("XCPU", libc::SIGXCPU, false),
        ("XFSZ", libc::SIGXFSZ, false),
    ] {
        let name = format!("SIG{signal}");
        let code = 128 + number;
        let (s, _) = run_sized(|timeouts| {
            let (bus, scene) = bus_and_scene_with(&format!("signal{code}"), |t| t, timeouts);
            let out = scene.parent().unwrap().join("run");
            let child = spawn_run(&scene, &out, "30s", &[]);
            assert!(
                bus.wait_until(Duration::from_secs(20), |b| all_torque(b, true)),
                "{name}: the run never enabled the servos"
            );
            // Let it move for a while.
            std::thread::sleep(Duration::from_millis(300));
            kill(&child, &format!("-{signal}"));
            if twice {
                std::thread::sleep(Duration::from_millis(1));
                kill(&child, &format!("-{signal}"));
            }
            let (c, text, took) = finish(child, Duration::from_secs(10));
            let s = summary(&out);
            let stall = bus.max_stall().as_secs_f64();
            if c == Some(3) && is_timing_fault(&s) {
                return (s, stall); // the machine's, before the signal: sized again
            }
            assert_eq!(c, Some(code), "{name}: {text}");
            assert!(
                took < Duration::from_secs(3),
                "{name}: the stop took {took:?}"
            );
            assert!(
                bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)),
                "{name}: torque still on after the stop"
            );
            let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
            let rows = csv.lines().count() - 1;
            assert!(rows >= 15, "{name}: {rows} rows");
            assert!(csv.ends_with('\n'), "{name}: the last row is cut");
            (s, stall)
        });
        assert_eq!(s["ended"], "signal", "{name}: {s}");
        assert!(
            s["ended_reason"].as_str().unwrap().contains(&name),
            "{}",
            s["ended_reason"]
        );
        assert_eq!(s["mode"], "realtime");
        let t_end = s["ended_t"].as_f64().unwrap();
        assert!(t_end > 0.2 && t_end < 25.0, "{name}: ended at {t_end}");
    }
}

/// The bus goes silent mid-run (every servo stops answering): the watchdog, at 50 ms,
/// faults after 50 ms of silence measured in seconds (a silent read blocks for its 5 ms
/// time-out, so counting 1 ms cycles would wait ten times longer), the message says the
/// real figure, the run ends at once (not at the end of its 30 s), torque is sent off. The
/// bus is still silent at the stop, so no servo confirms torque off: exit code 5 (a FAULT
/// whose drives were confirmed off exits 3: `a_torque_off_that_fails_once_is_retried`).
#[test]
fn a_silent_bus_faults_after_its_time_out_in_seconds_and_the_run_stops_at_once() {
    let _machine = beside_others();
    let (bus, scene) = bus_and_scene("silent_bus", |t| {
        t.replace("silent_timeout = \"20 ms\"", "silent_timeout = \"50 ms\"")
    });
    let (out, c, text, took) = run_into_silence(
        &bus,
        &scene,
        Duration::from_secs(20),
        Duration::from_millis(300),
        Duration::from_secs(10),
    );
    assert_eq!(c, Some(5), "{text}");
    assert!(
        took < Duration::from_secs(4),
        "the run took {took:?} after the silence"
    );
    let s = summary(&out);
    assert_eq!(s["ended"], "fault");
    assert_eq!(s["operating_state"], "FAULT");
    let msg = s["fault"]["message"].as_str().unwrap();
    let ms: f64 = msg
        .split("silent for ")
        .nth(1)
        .and_then(|r| r.split(" ms").next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no silence figure in `{msg}`"));
    // At the time-out, within one slow cycle: the 5 ms read time-out and the 1 ms period
    // (53.8 ms on a quiet machine), plus what this machine's measured jitter adds to a
    // cycle, plus how far this run's servo loop was behind its schedule at worst (its own
    // figure, `loops` of the summary: a host that stalls the servo thread 25 ms while the
    // bus is silent delays the check by as much; CI found 77.5 ms with the servo 35 ms
    // behind). The old cycle count would have said 20 ms and faulted after ~200 ms with
    // the loop on time.
    let behind_ms = s["loops"]
        .as_array()
        .and_then(|l| l.iter().find(|l| l["loop"] == "servo"))
        .and_then(|l| l["behind_max_us"].as_f64())
        .expect("the servo loop's figures")
        / 1e3;
    let slack = 20.0 + 2.0 * jitter().max.as_secs_f64() * 1e3 + behind_ms;
    eprintln!("faulted after {ms} ms of silence, the servo {behind_ms} ms behind at worst");
    assert!(
        (50.0..=55.0 + slack).contains(&ms),
        "faulted after {ms} ms of silence (jitter {:?}, the servo {behind_ms} ms behind at \
         worst): {msg}",
        jitter()
    );
    assert!(msg.contains("over its 50.0 ms time-out"), "{msg}");
    // The rows around the FAULT tell the truth (issue 18 item 4): the stop begins at or
    // after the fault, the last row says FAULT, and no row after the fault says ENABLED.
    let fault_t = s["fault"]["t"].as_f64().unwrap();
    assert!(s["ended_t"].as_f64().unwrap() >= fault_t, "{s:#}");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let state = header.iter().position(|h| *h == "operating_state").unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(
        rows.last().unwrap()[state],
        "FAULT",
        "{}",
        csv.lines().last().unwrap()
    );
    for r in &rows {
        let t: f64 = r[0].parse().unwrap();
        assert!(
            t < fault_t || r[state] == "FAULT",
            "a row at t = {t} s after the FAULT at {fault_t} s says {}",
            r[state]
        );
    }
    // Torque off was sent; the emulator's servos are silent but still obey writes.
    for id in 1..=8 {
        bus.set_silent(id, false);
    }
    assert!(bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)));
}

/// Without --realtime the Dynamixel scene runs in real time, never on the virtual clock:
/// a 2 s run takes at least 2 s of wall time.
#[test]
fn a_hardware_backend_is_never_driven_by_the_virtual_clock() {
    let _machine = beside_others();
    let mut took = Duration::ZERO;
    let mut text = String::new();
    let (s, _) = run_sized(|timeouts| {
        let (bus, scene) = bus_and_scene_with("never_lockstep", |t| t, timeouts);
        let out = scene.parent().unwrap().join("run");
        let child = spawn_run(&scene, &out, "2s", &[]);
        let (c, t, d) = finish(child, Duration::from_secs(20));
        let s = summary(&out);
        assert!(c == Some(0) || is_timing_fault(&s), "{t}");
        (took, text) = (d, t);
        (s, bus.max_stall().as_secs_f64())
    });
    assert!(
        took >= Duration::from_millis(1950),
        "a 2 s run took {took:?}"
    );
    assert!(
        text.contains("drives hardware: running in real time"),
        "{text}"
    );
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["ended"], "completed", "{text}");
    assert!(s["wall_time_s"].as_f64().unwrap() >= 1.95);
}

/// A second run on the same port is refused before it writes a byte, naming the port; the
/// first run goes on unharmed.
#[test]
fn a_second_run_on_the_same_port_is_refused_and_the_first_is_unharmed() {
    let _machine = beside_others();
    let mut first_out = PathBuf::new();
    let (s, _) = run_sized(|timeouts| {
        let (bus, scene) = bus_and_scene_with("port_lock", |t| t, timeouts);
        let dir = scene.parent().unwrap().to_path_buf();
        let first = spawn_run(&scene, &dir.join("first"), "3s", &[]);
        assert!(bus.wait_until(Duration::from_secs(20), |b| all_torque(b, true)));
        let second = spawn_run(&scene, &dir.join("second"), "3s", &[]);
        let (c2, text2, _) = finish(second, Duration::from_secs(20));
        assert_eq!(c2, Some(2), "the second run was not refused: {text2}");
        let port = bus.path().display().to_string();
        assert!(
            text2.contains(&format!("serial port {port} is in use")),
            "{text2}"
        );
        let (c1, text1, _) = finish(first, Duration::from_secs(20));
        let s = summary(&dir.join("first"));
        assert!(c1 == Some(0) || is_timing_fault(&s), "{text1}");
        first_out = dir.join("first");
        (s, bus.max_stall().as_secs_f64())
    });
    assert_eq!(s["ended"], "completed");
    assert_eq!(s["operating_state"], "ENABLED", "{}", s["fault"]);
    let csv = std::fs::read_to_string(first_out.join("trajectory.csv")).unwrap();
    assert_every_tick_logged(&s, &csv, 300);
}

/// A kinematic run stops on SIGINT the same way: summary with `ended: signal` and the
/// ticks it ran, exit code 130.
#[test]
fn sigint_stops_a_kinematic_run_with_its_summary_and_code_130() {
    let _machine = beside_others();
    let dir = temp_dir("kinematic_sigint");
    let out = dir.join("run");
    // 1000 s of suturing: far longer than the test waits.
    let child = spawn_run(
        &repo_root().join("tasks/suture_slu.toml"),
        &out,
        "1000s",
        &[],
    );
    // Until it has written rows.
    wait_for_bytes(
        &out.join("trajectory.csv"),
        100_000,
        Duration::from_secs(30),
    );
    kill(&child, "-INT");
    let (c, text, _) = finish(child, Duration::from_secs(10));
    assert_eq!(c, Some(130), "{text}");
    let s = summary(&out);
    assert_eq!(s["ended"], "signal");
    let run = s["ticks_run"].as_u64().unwrap();
    assert!(
        run > 0 && run < s["ticks"].as_u64().unwrap(),
        "{run} ticks run"
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(csv.ends_with('\n'), "the last row is cut");
    assert_eq!(
        csv.lines().count() - 1,
        run as usize,
        "rows vs ticks_run (one row per tick run; no final row after a signal)"
    );
}

/// A full disk stops a run in a controlled way, for the kinematic path and for a servo
/// run alike (whose motors are then deactivated): exit code 4, `ended: io_error` naming the
/// file and ENOSPC; the CSVs end in whole rows (a write cut by the full disk is taken
/// back), no `summary.json.tmp` is left, and the terminal says what was not written and
/// what is on disk. The disk is a real one: a 256 KiB tmpfs mounted in a private mount
/// namespace (`unshare`) over the output folder. (Issue 18 item 11; it used to be a
/// `trajectory.csv` link to /dev/full, which a run no longer writes through: item 8.)
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_stops_the_run_with_io_error_and_code_4() {
    let _machine = beside_others();
    for scene in ["tasks/suture_slu.toml", "tasks/suture_slu_servo.toml"] {
        let dir = temp_dir(&format!("full_disk_{}", scene.len()));
        let disk = dir.join("disk");
        let seen = dir.join("seen");
        std::fs::create_dir_all(&disk).unwrap();
        let script = format!(
            "mount -t tmpfs -o size=256k tmpfs '{disk}' || exit 99; \
             '{bin}' run '{scene}' --duration 30s --out '{disk}/run'; echo $? > '{dir}/code'; \
             cp -a '{disk}/run' '{seen}'",
            disk = disk.display(),
            bin = fulcrum_bin().display(),
            scene = repo_root().join(scene).display(),
            dir = dir.display(),
            seen = seen.display(),
        );
        let run = |flags: &str| {
            Command::new("unshare")
                .args([flags, "sh", "-c", &script])
                .output()
                .expect("unshare")
        };
        // A user namespace where the kernel allows one (no privilege needed), else root's.
        let mut o = run("-rm");
        if o.status.code() == Some(99) || !dir.join("code").exists() {
            o = run("-m");
        }
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let code = std::fs::read_to_string(dir.join("code")).unwrap_or_else(|_| {
            panic!("this test needs a private mount namespace (`unshare -rm` or, as root, `unshare -m`) to mount a small tmpfs: {text}")
        });
        assert_eq!(code.trim(), "4", "{scene}: {text}");
        assert!(text.contains("No space left on device"), "{scene}: {text}");
        assert!(text.contains("on disk in "), "{scene}: {text}");
        assert!(text.contains("not written: the plots"), "{scene}: {text}");
        assert!(
            !seen.join("summary.json.tmp").exists(),
            "{scene}: a .tmp was left"
        );
        let s = summary(&seen);
        if s["ended"] == "incomplete" {
            assert!(
                text.contains("not written: summary.json"),
                "{scene}: {text}"
            );
        } else {
            assert_eq!(s["ended"], "io_error", "{scene}");
            let reason = s["ended_reason"].as_str().unwrap();
            assert!(
                reason.contains("No space left on device"),
                "{scene}: {reason}"
            );
        }
        for csv in ["trajectory.csv", "timing.csv"] {
            let t = std::fs::read_to_string(seen.join(csv)).unwrap_or_default();
            assert!(
                t.is_empty() || t.ends_with('\n'),
                "{scene}: {csv} ends in a cut row"
            );
            let cols = t.lines().next().map_or(0, |h| h.split(',').count());
            assert!(
                t.lines().all(|l| l.split(',').count() == cols),
                "{scene}: {csv} has a row of another width"
            );
        }
        // It stopped at the failure, not after its 30 s of virtual time.
        let rows = std::fs::read_to_string(seen.join("trajectory.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        assert!(rows < 500, "{scene}: {rows} rows on a 256 KiB disk");
    }
}

/// Peak resident memory of a lockstep run of tasks/suture_slu_servo.toml lasting `secs`.
fn servo_scene_peak_rss(name: &str, secs: u64) -> u64 {
    let dir = temp_dir(name);
    let out = dir.join("run");
    let child = spawn_run(
        &repo_root().join("tasks/suture_slu_servo.toml"),
        &out,
        &format!("{secs}s"),
        &[],
    );
    let (c, text, _) = finish(child, Duration::from_secs(600));
    assert_eq!(c, Some(0), "{text}");
    let s = summary(&out);
    assert_eq!(s["ticks"], secs * 100);
    s["peak_rss_bytes"].as_u64().expect("peak_rss_bytes")
}

/// Memory does not grow with the run: 600 s of tasks/suture_slu_servo.toml (600,000 servo
/// cycles, 60,000 solves) peaks within 2 MB of what 60 s peaks at (the process's own
/// getrusage figure in summary.json). Before, per-cycle lateness and the whole trajectory
/// were kept: 130-160 MB per hour, 20 MB over these 540 s. The hour itself is the ignored
/// test below (16.7 MB peak, docs/teleop.md).
#[test]
fn the_servo_scenes_memory_does_not_grow_with_the_run() {
    let _machine = beside_others();
    let short = servo_scene_peak_rss("rss_60s", 60);
    let long = servo_scene_peak_rss("rss_600s", 600);
    println!(
        "suture_slu_servo peak RSS: 60 s {:.1} MB, 600 s {:.1} MB",
        short as f64 / 1e6,
        long as f64 / 1e6
    );
    assert!(
        long < short + 2_000_000,
        "peak RSS {long} bytes after 600 s, {short} after 60 s"
    );
}

/// One hour (3.6 million servo cycles, 360,000 solves) under 50 MB; 37 s of the test
/// suite's time, so run on request: `cargo test --test safe_runtime -- --ignored`.
#[test]
#[ignore = "long: one hour of the servo scene, 37 s; its figure in docs/teleop.md"]
fn an_hour_of_the_servo_scene_stays_under_50_mb() {
    let _machine = beside_others();
    let rss = servo_scene_peak_rss("one_hour", 3600);
    println!(
        "1 h of suture_slu_servo: peak RSS {:.1} MB",
        rss as f64 / 1e6
    );
    assert!(rss < 50_000_000, "peak RSS {rss} bytes");
}

/// A duration of 10⁷ s is a run like any other (it used to abort on an 80 GB allocation
/// after activating the motors): it runs until stopped.
#[test]
fn a_ten_million_second_duration_runs_until_stopped() {
    let _machine = beside_others();
    let dir = temp_dir("long_duration");
    let out = dir.join("run");
    let child = spawn_run(
        &repo_root().join("tasks/suture_slu_servo.toml"),
        &out,
        "1e7s",
        &[],
    );
    wait_for_bytes(&out.join("trajectory.csv"), 10_000, Duration::from_secs(30));
    kill(&child, "-INT");
    let (c, text, _) = finish(child, Duration::from_secs(10));
    assert_eq!(c, Some(130), "{text}");
    assert_eq!(summary(&out)["ended"], "signal");
}

/// Every complete line of a CSV is a whole row (as many fields as the header, none empty).
/// The file may end in an unterminated part of a row only where the kernel cut a write
/// when SIGKILL came (a write is stopped between two pages: at a file offset that is a
/// multiple of 4096); a reader drops that tail. Run-side buffering never cuts a row: rows
/// are handed to the OS whole. Returns whether the tail was cut.
fn assert_whole_rows(path: &Path) -> bool {
    let text = std::fs::read(path).unwrap();
    if text.is_empty() {
        return false;
    }
    let cut = !text.ends_with(b"\n");
    if cut {
        assert_eq!(
            text.len() % 4096,
            0,
            "{}: the file ends in a cut row at offset {} (not a page boundary: the run wrote it so)",
            path.display(),
            text.len()
        );
    }
    let text = String::from_utf8_lossy(&text);
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    let mut lines = complete.lines();
    let Some(header) = lines.next() else {
        return cut;
    };
    let fields = header.split(',').count();
    for (i, l) in lines.enumerate() {
        assert_eq!(
            l.split(',').count(),
            fields,
            "{}: row {} is not whole: {l}",
            path.display(),
            i + 1
        );
        for f in l.split(',') {
            assert!(
                !f.is_empty(),
                "{}: row {} has an empty field",
                path.display(),
                i + 1
            );
        }
    }
    cut
}

/// kill -9 at 24 moments (a kinematic and a servo run, from 30 ms to 1.2 s after the
/// start): every complete row on disk is whole (a tail cut by the kernel, at a page
/// boundary, is allowed and counted), and the run is marked incomplete (its summary says
/// `incomplete`, or there is none yet). The early moments may come before the run wrote
/// anything, so the checks are counted: at least a third of the trials must have had rows
/// and a summary to check (a loop whose every `if` found nothing used to pass). Then a run
/// killed once it has written rows, always: its summary says `incomplete`, its rows are
/// whole, and a new run in its folder is refused, naming the run in it.
#[test]
fn kill_9_at_any_moment_leaves_whole_rows_and_a_run_marked_incomplete() {
    let _machine = beside_others();
    let mut seed: u64 = 0x5eed;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        seed >> 33
    };
    let dir = temp_dir("kill_9");
    let (mut cut_tails, mut with_rows, mut with_summary) = (0, 0, 0);
    const TRIALS: usize = 24;
    for trial in 0..TRIALS {
        let scene = if trial % 2 == 0 {
            "tasks/suture_slu.toml"
        } else {
            "tasks/suture_slu_servo.toml"
        };
        let out = dir.join(format!("run{trial}"));
        let mut child = spawn_run(&repo_root().join(scene), &out, "1000s", &[]);
        let wait = 30 + next() % 1200;
        std::thread::sleep(Duration::from_millis(wait));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let mut rows = false;
        for f in ["trajectory.csv", "timing.csv"] {
            let p = out.join(f);
            if p.exists() {
                if assert_whole_rows(&p) {
                    cut_tails += 1;
                }
                rows |= f == "trajectory.csv" && data_rows(&p) > 0;
            }
        }
        with_rows += usize::from(rows);
        if let Ok(text) = std::fs::read_to_string(out.join("summary.json")) {
            let s: Value = serde_json::from_str(&text)
                .unwrap_or_else(|e| panic!("trial {trial}: summary.json unreadable ({e}): {text}"));
            assert_eq!(
                s["ended"], "incomplete",
                "trial {trial} ({scene}, {wait} ms)"
            );
            with_summary += 1;
        }
    }
    println!(
        "kill -9: {with_rows} of {TRIALS} trials had rows, {with_summary} a summary; \
         {cut_tails} files ended in a row the kernel cut at a page boundary"
    );
    assert!(
        with_rows >= TRIALS / 3 && with_summary >= TRIALS / 3,
        "too few trials had anything to check: {with_rows} with rows, {with_summary} with a summary"
    );
    // A run killed once it has written rows: marked incomplete, its folder not reused.
    let out = dir.join("late");
    let mut child = spawn_run(
        &repo_root().join("tasks/suture_slu_servo.toml"),
        &out,
        "1000s",
        &[],
    );
    wait_for_bytes(&out.join("trajectory.csv"), 20_000, Duration::from_secs(30));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(data_rows(&out.join("trajectory.csv")) > 0);
    assert_whole_rows(&out.join("trajectory.csv"));
    assert_eq!(summary(&out)["ended"], "incomplete");
    let child = spawn_run(&repo_root().join("tasks/suture_slu.toml"), &out, "1s", &[]);
    let (c, text, _) = finish(child, Duration::from_secs(20));
    assert_eq!(c, Some(2), "{text}");
    assert!(text.contains("it holds another run"), "{text}");
}

/// The complete data rows of a CSV (lines after the header that end in a newline).
fn data_rows(path: &Path) -> usize {
    let text = std::fs::read(path).unwrap();
    text.iter()
        .filter(|&&b| b == b'\n')
        .count()
        .saturating_sub(1)
}

/// Reliability row 20: the servo overruns N times in a row → FAULT. Here the bus goes
/// silent with the silence watchdog far away (10 s), so each read blocks for its 5 ms
/// time-out and every 1 ms cycle overruns: the fifth in a row faults, naming the period and
/// the count. (The bus is still silent at the stop: exit code 5, torque off unconfirmed.)
#[test]
fn five_servo_overruns_in_a_row_fault() {
    let _machine = alone();
    overruns_into_silence_fault("overruns", 5, |t| {
        let t = t.replace("overruns_to_fault = 25 ", "overruns_to_fault = 5 ");
        assert!(t.contains("overruns_to_fault = 5 "));
        t
    });
}

/// The overrun watchdog's default, 25 cycles in a row (reliability row 20), where the scene
/// does not set it: every emulated-bus test sets `overruns_to_fault` (sized from the
/// machine's jitter), so without this one the default was never run. The scene's line is
/// removed; the bus goes silent with the silence watchdog far away (10 s), each read blocks
/// for its 5 ms time-out and every cycle overruns: the 25th in a row faults.
#[test]
fn the_overrun_watchdog_faults_at_its_default_of_25_cycles() {
    let _machine = alone();
    overruns_into_silence_fault("overruns_default", 25, |t| {
        let line = t
            .lines()
            .find(|l| l.starts_with("overruns_to_fault = 25 "))
            .expect("the scene's overruns_to_fault line")
            .to_string();
        let t = t.replace(&format!("{line}\n"), "");
        assert!(!t.contains("overruns_to_fault"));
        t
    });
}

/// The Dynamixel scene edited by `edit`, with the silence watchdog 10 s away, run until
/// its servos are enabled; then the bus goes silent and every cycle overruns: the run must
/// fault at the `count`th in a row, exit 5 (torque off unconfirmed on the silent bus)
/// within 4 s, and the servos read torque off once they answer again. A watchdog of a few
/// cycles is a hair trigger: a loaded machine can stall the servo that long before the
/// bus goes silent: measured, the first 40 ms of a run (the servo's first transactions,
/// the emulator's thread beside the optimizer's first ticks on two cores) took 2-7 ms a
/// cycle in about one attempt of three. Such a run ends with exit 3 (the bus still
/// answered: torque off confirmed) and is the machine's, not the test's: it is run again,
/// after a pause, six attempts in all.
fn overruns_into_silence_fault(name: &str, count: u32, edit: impl Fn(String) -> String) {
    const ATTEMPTS: u32 = 6;
    for attempt in 1..=ATTEMPTS {
        let (bus, scene) = bus_and_scene(&format!("{name}{attempt}"), |t| {
            let t = edit(t).replace("silent_timeout = \"20 ms\"", "silent_timeout = \"10 s\"");
            assert!(t.contains("\"10 s\""));
            t
        });
        let (out, c, text, took) = run_into_silence(
            &bus,
            &scene,
            Duration::from_secs(20),
            Duration::from_millis(300),
            Duration::from_secs(10),
        );
        let s = summary(&out);
        let msg = s["fault"]["message"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        let expected = format!("the servo loop overran its 1.0 ms period {count} cycles in a row");
        if c == Some(3) && msg.contains("overran") && attempt < ATTEMPTS {
            eprintln!("attempt {attempt}: the machine stalled the servo before the silence: {msg}");
            std::thread::sleep(Duration::from_millis(500));
            continue;
        }
        if c == Some(3) && msg.contains(&expected) {
            // Every attempt stalled before the silence (a host loaded for the whole test):
            // the watchdog still faulted at exactly `count` in a row, on the machine's
            // stall, and the bus still answering confirmed torque off (exit 3). The
            // silence half is not reached; a_silent_bus_faults_… holds that one.
            eprintln!("attempt {attempt}: stalled again; the watchdog's count is what is checked");
            assert!(took < Duration::from_secs(4), "{took:?}");
            assert!(bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)));
            return;
        }
        assert_eq!(c, Some(5), "{text}");
        assert!(took < Duration::from_secs(4), "{took:?}");
        // Cycles are counted (a stall of the machine is one late cycle), so exactly this one.
        assert!(msg.contains(&expected), "{msg}");
        for id in 1..=8 {
            bus.set_silent(id, false);
        }
        assert!(bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)));
        return;
    }
}

/// Issue 18 item 2: a torque-off that fails is reported, not hidden. The bus goes silent
/// for good: the silence watchdog faults the run, the stop's deactivation fails on every
/// attempt (no servo acknowledges), and the run says so everywhere: exit code 5 (whatever
/// else ended it), `deactivated: false` and the error in summary.json and its
/// `ended_reason`, an error line on stderr, a fault in the log; the retries stay within
/// their bound.
#[test]
fn a_failed_torque_off_is_reported_with_exit_code_5() {
    let _machine = beside_others();
    let (bus, scene) = bus_and_scene("torque_off_fails", |t| t);
    let (out, c, text, took) = run_into_silence(
        &bus,
        &scene,
        Duration::from_secs(20),
        Duration::from_millis(200),
        Duration::from_secs(20),
    );
    assert_eq!(c, Some(5), "{text}");
    assert!(took < Duration::from_secs(4), "the stop took {took:?}");
    assert!(
        text.contains("error: backend `motors`: deactivate failed"),
        "{text}"
    );
    let s = summary(&out);
    assert_eq!(s["deactivated"], false, "{s}");
    let e = s["deactivation"]["error"].as_str().unwrap();
    assert!(
        e.contains("3 attempts:") && e.contains("may still hold torque"),
        "{e}"
    );
    assert!(
        s["ended_reason"]
            .as_str()
            .unwrap()
            .contains("deactivate failed"),
        "{}",
        s["ended_reason"]
    );
    let log = fulcrum_log::read(&out.join("run.mcap")).unwrap();
    assert!(
        log.messages.iter().any(|m| m.topic == "/faults"
            && m.value["message"]
                .as_str()
                .is_some_and(|x| x.contains("deactivate failed"))),
        "no fault for the failed deactivation in the log"
    );
}

/// The retry of item 2: the first torque-off attempt goes unanswered, the bus answers
/// again before the second, which succeeds: the run ends as its FAULT says (exit 3), with
/// `deactivation.attempts` = 2 and torque off.
#[test]
fn a_torque_off_that_fails_once_is_retried() {
    let _machine = beside_others();
    const WRITE: u8 = 0x03;
    let (bus, scene) = bus_and_scene("torque_off_retried", |t| t);
    let out = scene.parent().unwrap().join("run");
    let child = spawn_run(&scene, &out, "30s", &[]);
    assert!(bus.wait_until(Duration::from_secs(20), |b| all_torque(b, true)));
    std::thread::sleep(Duration::from_millis(200));
    let writes = bus.stats().count(WRITE);
    for id in 1..=8 {
        bus.set_silent(id, true);
    }
    // The first attempt writes torque off to all eight servos, unanswered.
    assert!(
        bus.wait_until(Duration::from_secs(10), |b| b.stats().count(WRITE)
            >= writes + 8),
        "no torque-off attempt"
    );
    for id in 1..=8 {
        bus.set_silent(id, false);
    }
    let (c, text, _) = finish(child, Duration::from_secs(20));
    assert_eq!(c, Some(3), "{text}");
    let s = summary(&out);
    assert_eq!(s["deactivated"], true, "{s}");
    assert_eq!(s["deactivation"]["attempts"], 2, "{s}");
    assert!(bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)));
}

/// Issue 18 item 1: closing the terminal of `fulcrum teleop` over the bus (the kernel's
/// SIGHUP to the terminal's process) is a controlled stop: exit code 129, torque off on
/// every servo (read back from the emulator), `ended: signal` naming SIGHUP. It used to
/// kill the process in 4 ms with torque on all eight servos.
#[test]
fn closing_the_terminal_of_a_teleop_run_turns_torque_off() {
    let _machine = beside_others();
    let (s, _) = run_sized(|timeouts| {
        let (bus, _) = bus_and_scene_with("teleop_hangup_bus", |t| t, timeouts);
        let dxl =
            std::fs::read_to_string(repo_root().join("tasks/suture_slu_dynamixel.toml")).unwrap();
        // The teleop scene over the emulated bus: its backend, servo and runtime tables.
        let tables = &dxl[dxl.find("[servo]").expect("a [servo] table")..]
            .replace("/dev/ttyUSB0", &bus.path().display().to_string());
        let teleop = std::fs::read_to_string(repo_root().join("tasks/teleop_slu_recorded.toml"))
            .unwrap()
            .replace(
                "file = \"recordings/",
                &format!("file = \"{}/tasks/recordings/", repo_root().display()),
            );
        let dir = temp_dir("teleop_hangup");
        let scene = dir.join("teleop_dxl.toml");
        std::fs::write(
            &scene,
            with_default_timeouts(&format!("{teleop}\n{tables}"), timeouts),
        )
        .unwrap();
        let out = dir.join("run");
        let o = Command::new(fulcrum_tests::python::python())
            .arg(repo_root().join("tests/python/teleop_hangup.py"))
            .arg(fulcrum_bin())
            .arg(&scene)
            .arg(&out)
            .output()
            .expect("python3 (the pty driver needs it)");
        let r: Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
            panic!(
                "{e}: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            )
        });
        assert_eq!(r["started"], true, "the screen never came up: {r}");
        let s = summary(&out);
        if r["exit"] == 3 && is_timing_fault(&s) {
            return (s, bus.max_stall().as_secs_f64());
        }
        assert_eq!(r["exit"], 129, "{r}");
        assert!(r["took_s"].as_f64().unwrap() < 3.0, "{r}");
        assert!(
            bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)),
            "torque still on after the terminal closed"
        );
        (s, bus.max_stall().as_secs_f64())
    });
    assert_eq!(s["ended"], "signal", "{s}");
    assert!(
        s["ended_reason"].as_str().unwrap().contains("SIGHUP"),
        "{}",
        s["ended_reason"]
    );
}

/// The kernel's own SIGPIPE, when a run writes to a stdout nobody reads (`fulcrum run … |
/// head -1` after head has gone), never ends a run: it completes (exit 0, `ended:
/// completed`), its prints failing quietly. (SIGPIPE sent by another process is a stop:
/// `every_stop_signal_stops_a_dynamixel_run_…`.)
#[test]
fn a_closed_stdout_never_ends_a_run() {
    let _machine = beside_others();
    let dir = temp_dir("closed_stdout");
    let out = dir.join("run");
    let mut child = Command::new(fulcrum_bin())
        .args(["run", "--no-plots", "--duration", "2s", "--out"])
        .arg(&out)
        .arg(repo_root().join("tasks/suture_slu.toml"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before the run prints anything.
    drop(child.stdout.take());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "{status:?}");
    let s = summary(&out);
    assert_eq!(s["ended"], "completed", "{s}");
}

/// Issue 20: the two-arm scene `tasks/two_slu_servo.toml` (the left arm on eight emulated
/// Dynamixel servos, the right one on simulated motors, one servo and one supervisor over
/// both), pointed at a fresh emulated bus, with time-outs sized as [`bus_and_scene_with`]'s.
/// The servos power on at tick 2048: the scene's zero offsets put the left arm's start
/// (θL 60°, δ 180°) there.
fn two_arm_bus_and_scene(name: &str, timeouts: Timeouts) -> (EmulatorHandle, PathBuf) {
    let servos: Vec<ServoConfig> = (1..=8u8).map(ServoConfig::xl430).collect();
    bus_and_scene_of(
        name,
        ("two_slu_servo", "two_arms.toml"),
        servos,
        |t| t,
        timeouts,
    )
}

/// The summary's backend parts: (name, plugin) each.
fn parts(s: &Value) -> Vec<(String, String)> {
    s["backend"]["parts"]
        .as_array()
        .unwrap_or_else(|| panic!("no backend parts: {s}"))
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["plugin"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

/// Two tools over two backends: SIGINT stops both arms, torque off on every emulated
/// servo of the left one, the right one's motors deactivated, exit 130; the right arm was
/// driven by the software PID (its tracking error is a motor's, not zero) and the left
/// by its position drives, both within the supervisor's tolerances.
#[test]
fn sigint_stops_both_arms_of_a_two_backend_run() {
    let _machine = beside_others();
    let (s, _) = run_sized(|timeouts| {
        let (bus, scene) = two_arm_bus_and_scene("two_arms_sigint", timeouts);
        let out = scene.parent().unwrap().join("run");
        let child = spawn_run(&scene, &out, "30s", &[]);
        assert!(
            bus.wait_until(Duration::from_secs(30), |b| all_torque(b, true)),
            "the run never enabled the left arm's servos"
        );
        std::thread::sleep(Duration::from_millis(1000));
        kill(&child, "-INT");
        let (c, text, took) = finish(child, Duration::from_secs(10));
        let s = summary(&out);
        let stall = bus.max_stall().as_secs_f64();
        if c == Some(3) && is_timing_fault(&s) {
            return (s, stall);
        }
        assert_eq!(c, Some(130), "{text}");
        assert!(took < Duration::from_secs(3), "the stop took {took:?}");
        assert!(
            bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)),
            "the left arm's torque is still on after the stop"
        );
        (s, stall)
    });
    assert_eq!(s["ended"], "signal", "{s}");
    assert_eq!(s["deactivated"], true, "{}", s["deactivation"]);
    assert_eq!(
        parts(&s),
        [
            ("left".to_string(), "dynamixel".to_string()),
            ("right".to_string(), "sim_motor".to_string())
        ]
    );
    assert_eq!(s["backend"]["command_mode"], "Mixed");
    assert_eq!(s["backend"]["parts"][0]["joints"][0], "lars_l.d1");
    assert_eq!(s["backend"]["parts"][1]["joints"][7], "slu_r.delta");
    let err = |j: &str| s["max_tracking_error"][j].as_f64().unwrap();
    // The right arm's motors lag their setpoint (a PID behind amplifiers), within the
    // supervisor's 1 deg; the pushed SLU bends, so its δ or θL lag is not zero.
    let right = err("slu_r.theta_l").max(err("slu_r.delta"));
    assert!(
        right > 0.0 && right < 1f64.to_radians(),
        "right arm lag {right} rad"
    );
    assert!(
        err("slu_l.delta") < 1f64.to_radians(),
        "{}",
        s["max_tracking_error"]
    );
}

/// A fault on one arm's backend: the left arm's bus falls silent (unplugged). The
/// supervisor faults the run naming `left`; both arms stop at once; torque-off is sent to
/// the left servos (they obey writes while silent: read back once they answer again) and
/// the right arm's motors are deactivated, which the summary says per backend; exit 5,
/// since the silent servos could not confirm torque off.
#[test]
fn a_silent_arm_faults_the_run_and_both_arms_stop() {
    let _machine = beside_others();
    let timeouts = jitter().timeouts();
    let (bus, scene) = two_arm_bus_and_scene("two_arms_silent", timeouts);
    let (out, c, text, took) = run_into_silence(
        &bus,
        &scene,
        Duration::from_secs(30),
        Duration::from_millis(500),
        Duration::from_secs(10),
    );
    assert_eq!(c, Some(5), "{text}");
    assert!(took < Duration::from_secs(4), "the stop took {took:?}");
    let s = summary(&out);
    assert_eq!(s["ended"], "fault");
    let msg = s["fault"]["message"].as_str().unwrap();
    assert!(msg.starts_with("backend `left` silent for"), "{msg}");
    let d = s["deactivation"]["error"].as_str().unwrap_or_default();
    assert!(d.contains("`right`: deactivated"), "{}", s["deactivation"]);
    assert!(d.contains("`left`: "), "{}", s["deactivation"]);
    for id in 1..=8 {
        bus.set_silent(id, false);
    }
    assert!(bus.wait_until(Duration::from_secs(1), |b| all_torque(b, false)));
}
