//! The adversarial corpus (issue 18): hostile scenes, files and command lines, each given
//! to `fulcrum check` and to `fulcrum run` (5 lockstep ticks). The floor, for every case:
//! no panic, no hang (each command ends within 5 s), and `check` and `run` agree (nothing
//! `check` accepts is refused by `run`, nothing `check` refuses runs). A case that is meant
//! to be refused is refused by both, with a located error (`file:line:col`) when the fault
//! is in the scene, and the text the case names.
//!
//! The cases are grown from the probe that found issue 18: absurd values where a number
//! goes (1e308, -1e308, 1e-308, NaN, ±inf, i64::MAX, a unit of the wrong kind), wrong
//! types, hostile names (paths, empty, long, not ASCII), files that are not files (a FIFO,
//! /dev/zero, a directory, invalid UTF-8, oversized), schedules and recordings out of
//! their bounds, and command lines asking for no tick or more than a run may have.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fulcrum_tests::{fulcrum_bin, repo_root, temp_dir};

/// What a case expects of both commands.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    /// Refused (exit 2) by both, the error containing this text; `located`: at a
    /// `SCENE:LINE:COL:` of the scene file.
    Refused { says: &'static str, located: bool },
    /// At an edge but valid: `check` accepts it and `run` does not refuse it (it completes
    /// or FAULTs, as the physics of the case decides).
    Accepted,
}

use Expect::{Accepted, Refused};

struct Case {
    name: String,
    /// The scene file's text (ignored when `file` is given).
    text: String,
    /// A file to use as the scene instead (a FIFO, a device).
    file: Option<PathBuf>,
    /// Extra arguments of `run` (and of `check` where it takes them: none).
    run_args: Vec<String>,
    expect: Expect,
}

/// Runs `fulcrum ARGS` with a 5 s limit: (exit code, stderr + stdout, wall time).
fn fulcrum(args: &[&str], cwd: &Path) -> (Option<i32>, String, Duration) {
    let mut child = Command::new(fulcrum_bin())
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn fulcrum");
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if t0.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "fulcrum {args:?} did not end within 5 s:\n{}{}",
                String::from_utf8_lossy(&o.stderr),
                String::from_utf8_lossy(&o.stdout)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let o = child.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    (o.status.code(), text, t0.elapsed())
}

fn shipped(name: &str) -> String {
    std::fs::read_to_string(repo_root().join("tasks").join(name)).unwrap()
}

/// The reference scene with its first `from` replaced by `to` (which must be there).
fn edit(base: &str, from: &str, to: &str) -> String {
    assert!(base.contains(from), "the scene changed: no `{from}`");
    base.replacen(from, to, 1)
}

fn refused(says: &'static str) -> Expect {
    Refused {
        says,
        located: true,
    }
}

/// Absurd values for a quantity key, and what each must be refused with.
fn absurd_quantities(unit: &str) -> Vec<(String, &'static str)> {
    vec![
        (format!("\"1e308 {unit}\""), "beyond any physical"),
        (format!("\"-1e308 {unit}\""), "beyond any physical"),
        (format!("\"nan {unit}\""), "is not a number"),
        (format!("\"inf {unit}\""), "is not a number"),
        ("nan".into(), "not finite"),
        ("inf".into(), "beyond any physical"),
        ("-inf".into(), "beyond any physical"),
        ("\"1e308 kg\"".into(), "is a mass"),
        ("true".into(), "must be"),
        ("[1, 2]".into(), "must be"),
        ("{ a = 1 }".into(), "must be"),
    ]
}

fn scene_cases() -> Vec<Case> {
    let base = shipped("suture_slu.toml");
    let mut cases = Vec::new();
    let mut add = |name: String, text: String, expect: Expect| {
        cases.push(Case {
            name,
            text,
            file: None,
            run_args: vec![],
            expect,
        })
    };
    // Task and robot parameters.
    for (key, from, unit) in [
        ("omega", "omega = \"1 deg/s\"", "deg/s"),
        ("epsilon", "epsilon = \"1e-4 mm\"", "mm"),
        ("weight_linear", "weight_linear = \"1000 s/mm\"", "s/mm"),
        ("length", "length = \"45 mm\"", "mm"),
        ("pitch_radius", "pitch_radius = \"10 mm\"", "mm"),
    ] {
        let k = from.split(" = ").next().unwrap();
        for (i, (v, says)) in absurd_quantities(unit).into_iter().enumerate() {
            add(
                format!("{key}_{i}"),
                edit(&base, from, &format!("{k} = {v}")),
                refused(says),
            );
        }
    }
    for (i, (v, says)) in absurd_quantities("mm").into_iter().enumerate() {
        add(
            format!("p_offset_{i}"),
            edit(
                &base,
                "p_offset = [\"0 mm\", \"0 mm\", \"-100 mm\"]",
                &format!("p_offset = [\"0 mm\", {v}, \"-100 mm\"]"),
            ),
            refused(says),
        );
    }
    // Integers.
    for (i, (v, says)) in [
        ("9223372036854775807", "out of range"),
        ("-1", "out of range"),
        ("1000000000000", "out of range"),
        ("3.5", "must be an integer"),
        ("\"8\"", "must be an integer"),
    ]
    .into_iter()
    .enumerate()
    {
        add(
            format!("facets_{i}"),
            edit(&base, "facets_n = 8", &format!("facets_n = {v}")),
            refused(says),
        );
        add(
            format!("backbones_{i}"),
            edit(&base, "backbones = 3", &format!("backbones = {v}")),
            refused(says),
        );
    }
    // The scene's own tables.
    for (i, (from, to, says)) in [
        ("dt = \"10 ms\"", "dt = \"1e308 s\"", "beyond any physical"),
        ("dt = \"10 ms\"", "dt = \"-10 ms\"", "finite and positive"),
        ("dt = \"10 ms\"", "dt = \"0 s\"", "finite and positive"),
        (
            "duration = \"90 s\"",
            "duration = \"1e-9 s\"",
            "shorter than one optimizer tick",
        ),
        (
            "duration = \"90 s\"",
            "duration = \"1e8 s\"",
            "more than a run may have",
        ),
        (
            "duration = \"90 s\"",
            "duration = \"-1 s\"",
            "finite and positive",
        ),
        ("solver = \"auto\"", "solver = \"../../bin/sh\"", "one of"),
        ("solver = \"auto\"", "solver = 3", "must be"),
        ("d1 = \"0 mm\"", "d1 = \"1e308 mm\"", "beyond any physical"),
        (
            "d1 = { lower = \"-250 mm\"",
            "d1 = { lower = \"-1e308 mm\"",
            "beyond any physical",
        ),
        (
            "theta4 = { lower = \"-80 deg\"",
            "theta4 = { lower = \"nan deg\"",
            "is not a number",
        ),
        (
            "theta4 = { lower = \"-80 deg\"",
            "theta4 = { lower = -inf",
            "beyond any physical",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        add(format!("tables_{i}"), edit(&base, from, to), refused(says));
    }
    // Names.
    for (i, name) in [
        "../../escaped",
        "/tmp/abs",
        "",
        "a b",
        "ünïcode",
        ".hidden",
        "x\\u0000y",
    ]
    .into_iter()
    .enumerate()
    {
        add(
            format!("scene_name_{i}"),
            edit(
                &base,
                "name = \"suture_slu\"",
                &format!("name = \"{name}\""),
            ),
            refused("not a name Fulcrum can use"),
        );
    }
    let long = "n".repeat(200);
    add(
        "scene_name_long".into(),
        edit(
            &base,
            "name = \"suture_slu\"",
            &format!("name = \"{long}\""),
        ),
        refused("not a name Fulcrum can use"),
    );
    for (i, name) in ["lars/../x", "a.b", "", "x y"].into_iter().enumerate() {
        add(
            format!("task_name_{i}"),
            edit(&base, "name = \"suture\"", &format!("name = \"{name}\"")),
            refused("not a name Fulcrum can use"),
        );
    }
    // The servo and the runtime.
    let servo = shipped("suture_slu_servo.toml");
    for (i, (from, to, says)) in [
        (
            "rate = \"1 kHz\"",
            "rate = \"1e12 Hz\"",
            "beyond any physical",
        ),
        (
            "rate = \"1 kHz\"",
            "rate = \"200 kHz\"",
            "cycles per optimizer tick",
        ),
        ("rate = \"1 kHz\"", "rate = \"0.001 Hz\"", "does not divide"),
        ("rate = \"1 kHz\"", "rate = \"350 Hz\"", "does not divide"),
        ("rate = \"1 kHz\"", "rate = \"nan Hz\"", "is not a number"),
        (
            "overruns_to_fault = 25",
            "overruns_to_fault = 99999999999",
            "above",
        ),
        ("overruns_to_fault = 25", "overruns_to_fault = 0", "below"),
        (
            "silent_timeout = \"20 ms\"",
            "silent_timeout = \"1e300 s\"",
            "beyond any physical",
        ),
        ("servo_priority = 90", "servo_priority = 1000", "above 99"),
        ("servo_priority = 90", "servo_priority = -5", "below"),
        (
            "effort_limit = \"12 V\"",
            "effort_limit = \"1e308 V\"",
            "beyond any physical",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        add(format!("servo_{i}"), edit(&servo, from, to), refused(says));
    }
    add(
        "servo_cpu".into(),
        format!("{servo}\n").replacen(
            "servo_priority = 90",
            "servo_priority = 90\nservo_cpu = 5000",
            1,
        ),
        refused("above 1023"),
    );
    // Live changes.
    let change = |at: &str, task: &str, p: &str, v: &str| {
        format!(
            "{base}\n[[change]]\nat = {at}\ntask = \"{task}\"\nparameter = \"{p}\"\nvalue = {v}\n"
        )
    };
    for (i, (text, says)) in [
        (
            change("\"-1 s\"", "suture", "omega", "\"2 deg/s\""),
            "before the run starts",
        ),
        (
            change("\"1e300 s\"", "suture", "omega", "\"2 deg/s\""),
            "beyond any physical",
        ),
        (
            change("\"1 s\"", "sutre", "omega", "\"2 deg/s\""),
            "no task `sutre`",
        ),
        (
            change("\"1 s\"", "suture", "omgea", "\"2 deg/s\""),
            "has no parameter `omgea`",
        ),
        (
            change("\"1 s\"", "suture", "omega", "\"2 kg\""),
            "is a mass",
        ),
        (
            change("\"1 s\"", "suture", "omega", "\"1e308 deg/s\""),
            "beyond any physical",
        ),
        (
            change("\"1 s\"", "suture", "frame", "\"lars.tool\""),
            "names the frame",
        ),
        (
            change("\"1 s\"", "suture", "facets_n", "16"),
            "changes the task's shape",
        ),
        (change("\"1 s\"", "suture", "omega", "[1, 2]"), "must be"),
    ]
    .into_iter()
    .enumerate()
    {
        add(format!("change_{i}"), text, refused(says));
    }
    // TOML that is not a scene.
    for (i, (text, says)) in [
        ("", "no robot"),
        ("[[robot]]\n", "plugin"),
        ("x = 1\n", "unknown"),
        (
            "[[robot]]\nplugin = \"lars\"\n[[robot]]\nplugin = \"lars\"\n",
            "a second robot named",
        ),
        (
            "[[robot]]\nname = \"r\"\nplugin = \"/dev/zero\"\n",
            "character device",
        ),
        ("[[robot]]\nname = \"r\"\nplugin = \"/\"\n", "a directory"),
        (
            "[[robot]]\nname = \"r\"\nplugin = \"/etc/passwd\"\n",
            "not a loadable library",
        ),
        (&"[a]\n".repeat(3), "TOML syntax"),
        (
            &format!("{}1{}", "[".repeat(1000), "]".repeat(1000)),
            "TOML syntax",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        add(format!("toml_{i}"), text.to_string(), refused(says));
    }
    // At the edges, but valid: check and run agree.
    let servo_base = shipped("suture_slu_servo.toml");
    for (i, text) in [
        edit(&base, "epsilon = \"1e-4 mm\"", "epsilon = \"1e-300 mm\""),
        edit(&base, "omega = \"1 deg/s\"", "omega = \"0 deg/s\""),
        edit(&base, "omega = \"1 deg/s\"", "omega = \"1000 rad/s\""),
        edit(&base, "facets_n = 8", "facets_n = 256"),
        edit(&base, "duration = \"90 s\"", "duration = \"10 ms\""),
        edit(&base, "name = \"suture_slu\"", &format!("name = \"{}\"", &"a.b-c_9".repeat(10)[..64])),
        edit(&servo_base, "rate = \"1 kHz\"", "rate = \"100 kHz\""),
        edit(&servo_base, "servo_priority = 90", "servo_priority = 99"),
        format!("{base}\n[[change]]\nat = \"1e8 s\"\ntask = \"suture\"\nparameter = \"omega\"\nvalue = \"2 deg/s\"\n"),
        format!("{base}\n[[change]]\nat = \"0 s\"\ntask = \"suture\"\nparameter = \"epsilon\"\nvalue = \"2e-4 mm\"\n"),
    ]
    .into_iter()
    .enumerate()
    {
        add(format!("edge_{i}"), text, Accepted);
    }
    cases
}

/// Files that are not scene files, and hostile recordings.
fn file_cases(dir: &Path) -> Vec<Case> {
    let mut cases = Vec::new();
    let fifo = dir.join("fifo.toml");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success(), "mkfifo");
    let not_files: Vec<(&str, PathBuf, &'static str)> = vec![
        ("fifo", fifo.clone(), "a FIFO"),
        ("dev_zero", "/dev/zero".into(), "a character device"),
        ("dev_null", "/dev/null".into(), "a character device"),
        ("directory", dir.to_path_buf(), "a directory"),
        ("missing", dir.join("no_such.toml"), "No such file"),
    ];
    for (name, path, says) in not_files {
        cases.push(Case {
            name: format!("file_{name}"),
            text: String::new(),
            file: Some(path),
            run_args: vec![],
            expect: Refused {
                says,
                located: false,
            },
        });
    }
    let utf8 = dir.join("latin1.toml");
    std::fs::write(&utf8, b"[scene]\ndescription = \"caf\xe9\"\n").unwrap();
    cases.push(Case {
        name: "file_latin1".into(),
        text: String::new(),
        file: Some(utf8),
        run_args: vec![],
        expect: refused("not UTF-8"),
    });
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; (16 << 20) + 1]).unwrap();
    cases.push(Case {
        name: "file_oversized".into(),
        text: String::new(),
        file: Some(big),
        run_args: vec![],
        expect: Refused {
            says: "over the",
            located: false,
        },
    });
    // Recordings.
    let teleop = shipped("teleop_slu_recorded.toml");
    let recording = |name: &str, body: &[u8]| -> String {
        let f = dir.join(format!("{name}.csv"));
        std::fs::write(&f, body).unwrap();
        teleop.replacen(
            "file = \"recordings/",
            &format!("file = \"{}\" # ", f.display()),
            1,
        )
    };
    let fifo_rec = dir.join("fifo.csv");
    assert!(Command::new("mkfifo")
        .arg(&fifo_rec)
        .status()
        .unwrap()
        .success());
    for (name, text, says) in [
        (
            "rec_negative_time",
            recording("neg", b"t,vx,vy,vz,wx,wy,wz\n-1,0,0,0,0,0,0\n"),
            "times must be increasing, from 0 s",
        ),
        (
            "rec_huge_speed",
            recording("huge", b"t,vx,vy,vz,wx,wy,wz\n0,1e308,0,0,0,0,0\n"),
            "beyond any physical speed",
        ),
        (
            "rec_garbage",
            recording("garbage", b"\x00\x01\x02\xff\xfe"),
            "not UTF-8",
        ),
        (
            "rec_fifo",
            teleop.replacen(
                "file = \"recordings/",
                &format!("file = \"{}\" # ", fifo_rec.display()),
                1,
            ),
            "a FIFO",
        ),
        (
            "rec_dev_zero",
            teleop.replacen("file = \"recordings/", "file = \"/dev/zero\" # ", 1),
            "a character device",
        ),
    ] {
        cases.push(Case {
            name: name.into(),
            text,
            file: None,
            run_args: vec![],
            expect: refused(says),
        });
    }
    cases
}

/// Command lines around a good scene.
fn command_cases() -> Vec<Case> {
    let base = shipped("suture_slu.toml");
    [
        ("1e16s", "more than a run may have"),
        ("1e-9s", "shorter than one optimizer tick"),
        ("-1s", "must be positive"),
        ("nan", "is not a number"),
        ("inf", "is not a number"),
        ("5 kg", "not a time"),
        ("abc", "--duration"),
    ]
    .into_iter()
    .enumerate()
    .map(|(i, (d, says))| Case {
        name: format!("duration_{i}"),
        text: base.clone(),
        file: None,
        run_args: vec![format!("--duration={d}")],
        expect: Refused {
            says,
            located: false,
        },
    })
    .collect()
}

fn check_case(dir: &Path, c: &Case) {
    let scene = match &c.file {
        Some(f) => f.clone(),
        None => {
            let p = dir.join(format!("{}.toml", c.name));
            std::fs::write(&p, &c.text).unwrap();
            p
        }
    };
    let scene_s = scene.to_string_lossy().into_owned();
    let out = dir.join(format!("out-{}", c.name));
    let out_s = out.to_string_lossy().into_owned();
    let (check, check_text, _) = fulcrum(&["check", &scene_s], dir);
    let mut run_args: Vec<&str> = vec!["run", "--no-plots"];
    if !c.run_args.iter().any(|a| a.starts_with("--duration")) {
        run_args.extend(["--duration", "0.05s"]);
    }
    run_args.extend(c.run_args.iter().map(String::as_str));
    run_args.extend(["--out", &out_s, &scene_s]);
    let (run, run_text, _) = fulcrum(&run_args, dir);
    for (what, text) in [("check", &check_text), ("run", &run_text)] {
        assert!(
            !text.contains("panicked") && !text.contains("RUST_BACKTRACE"),
            "{}: {what} panicked:\n{text}",
            c.name
        );
    }
    match c.expect {
        Accepted => {
            assert_eq!(
                check,
                Some(0),
                "{}: check refused an edge case:\n{check_text}",
                c.name
            );
            assert!(
                matches!(run, Some(0) | Some(3)),
                "{}: check accepted it but run exit {run:?}:\n{run_text}",
                c.name
            );
        }
        Refused { says, located } => {
            // `check` takes no --duration: a command-line case is the run's alone.
            let cmds: &[(&str, Option<i32>, &String)] = if c.run_args.is_empty() {
                &[("check", check, &check_text), ("run", run, &run_text)]
            } else {
                &[("run", run, &run_text)]
            };
            for (what, code, text) in cmds {
                assert_eq!(
                    *code,
                    Some(2),
                    "{}: {what} did not refuse it:\n{text}",
                    c.name
                );
                assert!(
                    text.contains(says),
                    "{}: {what} does not say `{says}`:\n{text}",
                    c.name
                );
                if located {
                    let loc = format!("{scene_s}:");
                    let at = text.find(&loc).map(|i| &text[i + loc.len()..]);
                    let ok = at.is_some_and(|r| {
                        let mut it = r.splitn(3, ':');
                        it.next().is_some_and(|l| l.parse::<u32>().is_ok())
                            && it.next().is_some_and(|c| c.parse::<u32>().is_ok())
                    });
                    assert!(ok, "{}: {what}: no {loc}LINE:COL in:\n{text}", c.name);
                }
            }
        }
    }
}

#[test]
fn a_hundred_hostile_inputs_are_refused_where_they_are_written_and_nothing_panics_or_hangs() {
    let dir = temp_dir("hostile");
    let mut cases = scene_cases();
    cases.extend(file_cases(&dir));
    cases.extend(command_cases());
    assert!(cases.len() >= 100, "{} cases", cases.len());
    println!("{} hostile cases", cases.len());
    // Two workers: each case spawns two short processes.
    let cases = std::sync::Mutex::new(cases.into_iter().collect::<Vec<_>>());
    let failures = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..3 {
            s.spawn(|| loop {
                let Some(c) = cases.lock().unwrap().pop() else {
                    return;
                };
                let r =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check_case(&dir, &c)));
                if let Err(e) = r {
                    let msg = e
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    failures.lock().unwrap().push(msg);
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n---\n")
    );
}
