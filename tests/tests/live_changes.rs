//! Live parameter changes (reliability row 19), driven by a scene's `[[change]]`
//! schedule through the same path a console's `set` takes: validated by the scene's rules,
//! applied atomically between two ticks, logged with the tick, refused with the reason and
//! nothing changed.

use std::path::Path;

use fulcrum_tests::{repo_root, temp_dir, write_scene};
use serde_json::Value;

fn change(at: &str, task: &str, parameter: &str, value: &str) -> String {
    format!(
        "\n[[change]]\nat = \"{at}\"\ntask = \"{task}\"\nparameter = \"{parameter}\"\nvalue = {value}\n"
    )
}

/// A change the scene marks as meant to be refused (`fulcrum check` refuses any other
/// that the run would refuse).
fn refused_change(at: &str, task: &str, parameter: &str, value: &str) -> String {
    change(at, task, parameter, value) + "expect = \"refused\"\n"
}

/// Five changes that must each be refused: a wrong dimension, out of range, one that would
/// change the QP's shape, an unknown task, an unknown parameter.
fn refused() -> String {
    [
        refused_change("40 s", "suture", "epsilon", "\"2e-4 kg\""),
        refused_change("41 s", "suture", "epsilon", "\"-1 mm\""),
        refused_change("42 s", "suture", "facets_n", "16"),
        refused_change("43 s", "sutre", "omega", "\"1 deg/s\""),
        refused_change("44 s", "suture", "omgea", "\"1 deg/s\""),
    ]
    .concat()
}

fn run(dir: &Path, name: &str, extra: &str) -> (Value, String) {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml")).unwrap();
    let scene = write_scene(dir, &format!("{name}.toml"), &format!("{text}{extra}"));
    let out = dir.join(name);
    let s = fulcrum_tests::run_scene(&scene, &out, &["--no-plots"]);
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    (serde_json::from_str(&s).unwrap(), csv)
}

#[test]
fn a_refused_change_changes_nothing_and_says_why() {
    let dir = temp_dir("live_refused");
    let (_, base) = run(&dir, "base", "");
    let (s, csv) = run(&dir, "refused", &refused());
    assert!(csv == base, "a refused change changed the trajectory");
    let c = &s["changes"];
    assert_eq!(c["applied"], 0, "{c}");
    assert_eq!(c["refused"], 5, "{c}");
    let why: Vec<&str> = c["first"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["result"].as_str().unwrap())
        .collect();
    for (w, expected) in why.iter().zip([
        "is a mass (kg), but `epsilon` is a length (m)",
        "`epsilon` = -0.001 m is out of range",
        "changes the task's shape",
        "no task `sutre`; tasks: suture,",
        "plugin `suture` has no parameter `omgea`; one of: frame, omega",
    ]) {
        assert!(w.contains(expected), "{w:?} does not say {expected:?}");
    }
    // Each logged with its tick, in run.mcap's /events.
    let dir_out = dir.join("refused");
    let log = fulcrum_log::read(&dir_out.join("run.mcap")).unwrap();
    let events: Vec<&Value> = log
        .messages
        .iter()
        .filter(|m| m.topic == "/events")
        .map(|m| &m.value)
        .collect();
    assert_eq!(events.len(), 5);
    assert_eq!(events[0]["tick"], 4000);
    assert_eq!(events[0]["applied"], false);
    assert_eq!(events[4]["tick"], 4400);
}

#[test]
fn an_applied_change_takes_effect_between_two_ticks_and_is_logged() {
    let dir = temp_dir("live_applied");
    let (_, base) = run(&dir, "base", "");
    // At 30 s the suture turns twice as fast: 30 s at 1 deg/s, then 60 s at 2 deg/s.
    let (s, csv) = run(
        &dir,
        "applied",
        &format!(
            "{}{}",
            change("30 s", "suture", "omega", "\"2 deg/s\""),
            refused()
        ),
    );
    let c = &s["changes"];
    assert_eq!(
        (c["applied"].as_u64(), c["refused"].as_u64()),
        (Some(1), Some(5)),
        "{c}"
    );
    let first = &c["first"][0];
    assert_eq!(first["tick"], 3000, "{first}");
    assert_eq!(first["applied"], true);
    assert!(
        first["result"].as_str().unwrap().ends_with("rad/s"),
        "{first}"
    );
    let rot = s["rotation_deg"].as_f64().unwrap();
    assert!(
        (rot - 150.0).abs() < 1e-6,
        "rotation {rot} deg, expected 150"
    );
    // Atomic between two ticks: every row up to tick 3000's state (planned before the
    // change) is the unchanged run's, byte for byte; the next one is not.
    let (a, b): (Vec<&str>, Vec<&str>) = (base.lines().collect(), csv.lines().collect());
    for k in 0..=3001 {
        assert_eq!(a[k], b[k], "row {k} (tick {})", k as i64 - 1);
    }
    assert_ne!(a[3002], b[3002], "tick 3001 runs with the new ω");
    // The suture centre stays within its sphere across the change.
    assert!(
        s["max_drift_m"].as_f64().unwrap() < 1e-7,
        "{}",
        s["max_drift_m"]
    );
}

/// A fixture's parameters change live too: its `shape` has no default, and a change of
/// another parameter validates against the values in force, not the declared defaults.
#[test]
fn a_fixture_takes_a_live_change_of_its_radius() {
    let dir = temp_dir("live_fixture");
    let text = std::fs::read_to_string(repo_root().join("tasks/channel_slu.toml")).unwrap();
    let extra = change("5 s", "lump", "radius", "\"6 mm\"");
    let scene = write_scene(&dir, "fixture.toml", &format!("{text}{extra}"));
    let out = dir.join("out");
    let s: Value =
        serde_json::from_str(&fulcrum_tests::run_scene(&scene, &out, &["--no-plots"])).unwrap();
    let c = &s["changes"];
    assert_eq!(c["applied"], 1, "{c}");
    assert_eq!(c["first"][0]["result"], "0.006 m", "{c}");
}

/// A change on which the plugin's `init` panics (or refuses) is refused and changes
/// nothing: the `#[plugin]`-generated `reconfigure` runs `init` under `catch_unwind` and
/// puts the old values back (and re-runs `init` on them), so the instance is as it was.
/// The fixture task `fragile_task` (tests/fixtures) shows its level and what `init`
/// derived from it as outputs: after the panic both still show the last applied change,
/// and the run is byte-identical to one with only that change.
#[test]
fn a_change_that_makes_init_panic_is_refused_and_changes_nothing() {
    let dir = temp_dir("live_panic");
    let fixtures = fulcrum_tests::fixture_dir();
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml"))
        .unwrap()
        .replacen(
            "[scene]\n",
            &format!("[scene]\nplugin_path = [{:?}]\n", fixtures.display().to_string()),
            1,
        )
        + "\n[[task]]\nname = \"fragile\"\nplugin = \"fragile_task\"\nparameters = { level = 1.0 }\n";
    let applied = change("1 s", "fragile", "level", "3.0");
    let run = |name: &str, extra: &str| -> (Value, String) {
        let scene = write_scene(
            &dir,
            &format!("{name}.toml"),
            &format!("{text}{applied}{extra}"),
        );
        let out = dir.join(name);
        let s = fulcrum_tests::run_scene(&scene, &out, &["--no-plots", "--duration", "4s"]);
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        (serde_json::from_str(&s).unwrap(), csv)
    };
    let (base, base_csv) = run("only_applied", "");
    assert_eq!(base["changes"]["applied"], 1, "{}", base["changes"]);
    let (s, csv) = run(
        "with_refusals",
        &[
            refused_change("2 s", "fragile", "level", "20.0"),
            refused_change("3 s", "fragile", "level", "7.0"),
        ]
        .concat(),
    );
    let c = &s["changes"];
    assert_eq!(
        (c["applied"].as_u64(), c["refused"].as_u64()),
        (Some(1), Some(2)),
        "{c}"
    );
    let why: Vec<&str> = c["first"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["applied"] == false)
        .map(|e| e["result"].as_str().unwrap())
        .collect();
    assert!(
        why[0].contains("panicked") && why[0].contains("old ones are back"),
        "{why:?}"
    );
    assert!(why[1].contains("above 5"), "{why:?}");
    let level = fulcrum_tests::csv_column(&csv, "fragile.level");
    let derived = fulcrum_tests::csv_column(&csv, "fragile.derived");
    let last = level.len() - 2; // the last tick (the final row repeats its outputs)
    assert_eq!(
        (level[last], derived[last]),
        (3.0, 6.0),
        "the instance after the refusals"
    );
    assert!(csv == base_csv, "the refused changes changed the run");
}

/// Issue 18 item 3: a live change may not make the robot jump. A task's frame does not
/// change while running (`suture.frame = "lars.tool"` at 0.6 s once moved d1 by 16.6 mm in
/// one tick): refused, and `fulcrum check` refuses it in a schedule unless it is marked
/// `expect = "refused"`. A change whose first tick would move a joint past its speed bound
/// (ω of 500 deg/s asks the LARS's d2, a joint without `max_speed`, for 0.74 m/s; the
/// live-change bound is 20 mm/s) is undone and the tick solved again without it. The joints follow
/// the run without the changes: to the bit up to the undone change, then within 1e-12 of
/// their range (the second solve of that tick starts from the first one's working set).
#[test]
fn a_change_that_would_make_the_robot_jump_is_refused_and_nothing_moves() {
    let dir = temp_dir("live_jump");
    let (_, base) = run(&dir, "base", "");
    let frame = refused_change("0.6 s", "suture", "frame", "\"lars.tool\"");
    let fast = change("0.7 s", "suture", "omega", "\"500 deg/s\"");
    let (s, csv) = run(&dir, "jump", &format!("{frame}{fast}"));
    let (a, b): (Vec<&str>, Vec<&str>) = (base.lines().collect(), csv.lines().collect());
    assert_eq!(a.len(), b.len());
    for k in 0..=70 {
        assert_eq!(
            a[k], b[k],
            "row {k}: the refused frame change moved something"
        );
    }
    let joints = [
        "d1", "d2", "d3", "theta4", "theta5", "theta6", "theta_l", "delta",
    ];
    for j in joints {
        let (x, y) = (
            fulcrum_tests::csv_column(&base, j),
            fulcrum_tests::csv_column(&csv, j),
        );
        let range = x.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-3);
        let worst = x
            .iter()
            .zip(&y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(
            worst <= 1e-12 * range,
            "{j}: {worst:e} from the run without changes"
        );
    }
    let c = &s["changes"];
    assert_eq!(
        (c["applied"].as_u64(), c["refused"].as_u64()),
        (Some(0), Some(2)),
        "{c}"
    );
    let why: Vec<&str> = c["first"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["result"].as_str().unwrap())
        .collect();
    assert!(
        why[0].contains("names the frame the task acts on"),
        "{why:?}"
    );
    assert!(
        why[1].contains("would move joint `d2` at 7.41") && why[1].contains("undone"),
        "{why:?}"
    );
    // Unmarked, check refuses the frame change where it is written.
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml")).unwrap();
    let bad = write_scene(
        &dir,
        "bad.toml",
        &format!(
            "{text}{}",
            change("0.6 s", "suture", "frame", "\"lars.tool\"")
        ),
    );
    let (code, _, err) = fulcrum_tests::run_fulcrum(["check".as_ref(), bad.as_os_str()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("names the frame the task acts on"), "{err}");
}
