//! The engine's safety nets, each provoked from a scene a user could write and checked from
//! the CLI's summary: the fallback solver (counted apart, never silent), the solve budget
//! (over budget holds and is counted), the iteration cap, clarabel with priority levels
//! (held rows pass the row check), and `fulcrum check` refusing what `run` refuses (NaN,
//! counts past their bounds, durations that cannot fit) at the key's file:line:col.

use std::ffi::OsStr;
use std::path::Path;

use fulcrum_tests::{repo_root, run_fulcrum, temp_dir, with_optimizer_lines, write_scene};
use serde_json::Value;

fn run_cli(args: &[&str], scene: &Path) -> (i32, String, String) {
    run_fulcrum(args.iter().map(OsStr::new).chain([scene.as_os_str()]))
}

fn run(name: &str, text: &str, extra: &[&str]) -> (Value, String) {
    run_ending(name, text, extra, 0)
}

/// As [`run`], for a run that must end with exit code `code`.
fn run_exiting(name: &str, text: &str, extra: &[&str], code: i32) -> Value {
    run_ending(name, text, extra, code).0
}

/// The scene `text` run with `--no-plots` and `extra`; it must exit with `code`.
fn run_ending(name: &str, text: &str, extra: &[&str], code: i32) -> (Value, String) {
    let dir = temp_dir(name);
    let scene = write_scene(&dir, &format!("{name}.toml"), text);
    let args: Vec<&str> = ["--no-plots"]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
    let (summary, stdout) = fulcrum_tests::run_scene_exiting(&scene, &dir.join("out"), &args, code);
    (serde_json::from_str(&summary).unwrap(), stdout)
}

/// The reference rigid-tool scene with theta4 limited to ±20° and `extra` lines added to
/// its `[optimizer]` table in place of `solver = "auto"` (the dense solver is set): theta4 binds at t ≈ 30 s, and the working set changes there.
fn rigid_limited(extra: &str) -> String {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_rigid.toml")).unwrap();
    let text = text.replace(
        r#"theta4 = { lower = "-80 deg", upper = "80 deg" }"#,
        r#"theta4 = { lower = "-20 deg", upper = "20 deg" }"#,
    );
    assert!(text.contains(r#"upper = "20 deg""#), "the scene changed");
    assert!(text.contains("solver = \"auto\"\n"), "the scene changed");
    text.replacen(
        "solver = \"auto\"\n",
        &format!("solver = \"dense\"\n{extra}\n"),
        1,
    )
}

fn count(s: &Value, status: &str) -> u64 {
    s["status_counts"][status].as_u64().unwrap_or(0)
}

/// A dense solver capped at 1 working-set change fails wherever the active set changes by
/// more; the clarabel fallback solves those ticks within the tick. The run completes with
/// every tick solved, and the summary and the printout say that the primary failed, on how
/// many ticks, and where first.
#[test]
fn a_failing_primary_is_rescued_by_the_fallback_and_counted_apart() {
    let (s, out) = run(
        "fallback_rescues",
        &rigid_limited("max_iterations = 1"),
        &["--duration", "40s"],
    );
    assert_eq!(count(&s, "solved"), 4000, "{}", s["status_counts"]);
    let fb = &s["fallback"];
    let failures = fb["primary_failures"].as_u64().unwrap();
    assert!(failures > 0, "{fb}");
    assert_eq!(fb["fallback_successes"], failures, "{fb}");
    assert_eq!(fb["primary"], "dense", "{fb}");
    let first = &fb["first_primary_failure"];
    assert!(
        first["primary"]
            .as_str()
            .is_some_and(|p| p.contains("iteration limit")),
        "{first}"
    );
    // theta4 binds near 30 s: before it the warm start needs at most one change a tick.
    let tick = first["tick"].as_u64().unwrap();
    assert!(
        (2000..3500).contains(&tick),
        "first primary failure at tick {tick}"
    );
    assert!(
        out.contains("FALLBACK") && out.contains(&format!("failed on {failures} ticks")),
        "the run's printout must say so:\n{out}"
    );
}

/// The same scene without a fallback: the primary's failures are failed ticks (held), not
/// hidden, the summary's first failure names the iteration limit, and the third in a row
/// is a FAULT (reliability row 8; exit code 3): at t = 30.6 s, where theta4 binds.
#[test]
fn without_a_fallback_the_same_failures_hold_and_are_counted() {
    let s = run_exiting(
        "fallback_none",
        &rigid_limited("max_iterations = 1\nfallback = \"none\""),
        &["--duration", "40s"],
        3,
    );
    assert_eq!(count(&s, "failed"), 3, "{}", s["status_counts"]);
    assert_eq!(s["ended"], "fault");
    assert!(
        s["ended_reason"]
            .as_str()
            .is_some_and(|r| r.contains("the QP failed 3 ticks in a row")),
        "{}",
        s["ended_reason"]
    );
    assert_eq!(s["fallback"]["primary_failures"], 0);
    assert!(
        s["first_failure"]["detail"]
            .as_str()
            .is_some_and(|d| d.contains("iteration limit")),
        "{}",
        s["first_failure"]
    );
}

/// Reliability row 9: a solve over its time budget holds and is counted. A budget of 1 ns
/// cannot be met by any solve, so every tick is over budget and nothing moves; with
/// `qp_failures_to_fault` raised the run goes on and counts all 50 (with the default, 3,
/// the third is a FAULT: row 8).
#[test]
fn a_solve_over_its_budget_holds_and_is_counted() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml")).unwrap();
    let text = with_optimizer_lines(&text, "max_solve_time = \"1 ns\"\nfallback = \"none\"");
    let s = run_exiting("over_budget_default", &text, &["--duration", "0.5s"], 3);
    assert_eq!(count(&s, "over_budget"), 3, "{}", s["status_counts"]);
    assert_eq!(s["ended"], "fault");
    let text = format!("{text}\n[servo]\nqp_failures_to_fault = 1000000\n");
    let (s, _) = run("over_budget", &text, &["--duration", "0.5s"]);
    assert_eq!(count(&s, "over_budget"), 50, "{}", s["status_counts"]);
    assert_eq!(count(&s, "solved"), 0, "{}", s["status_counts"]);
    for (j, e) in s["joint_excursion"].as_object().unwrap() {
        assert_eq!(e.as_f64().unwrap(), 0.0, "{j} moved on over-budget ticks");
    }
    assert!(
        s["first_failure"]["detail"]
            .as_str()
            .is_some_and(|d| d.contains("over its budget")),
        "{}",
        s["first_failure"]
    );
}

/// Clarabel with priority levels: the held rows of the levels above are equalities in its
/// zero cone, and the row check (which covers them) passes on every tick. 3,000 ticks here
/// (the failures used to begin at tick 182); the full 9,000 of the scenes in tasks/bench
/// are in docs/engine.md.
#[test]
fn clarabel_with_two_and_three_levels_passes_the_row_check() {
    for scene in ["levels_2_clarabel", "levels_3_clarabel"] {
        let text =
            std::fs::read_to_string(repo_root().join(format!("tasks/bench/{scene}.toml"))).unwrap();
        let text = with_optimizer_lines(&text, "fallback = \"none\"");
        let (s, _) = run(scene, &text, &["--duration", "30s"]);
        assert_eq!(count(&s, "solved"), 3000, "{scene}: {}", s["status_counts"]);
        assert_eq!(s["row_check"]["ticks_refused"], 0, "{scene}");
        assert!(
            s["row_check"]["max_scaled_violation"].as_f64().unwrap() <= 1e-6,
            "{scene}: {}",
            s["row_check"]
        );
        // The suture task at level 0 holds: the rotation is the paper's.
        let rot = s["rotation_deg"].as_f64().unwrap();
        assert!((rot - 30.0).abs() < 1e-6, "{scene}: rotation {rot} deg");
    }
}

/// `fulcrum check` refuses, at the key's location, what `run` refuses: a NaN in a task's
/// parameter, a count past its declared bound (which used to abort on a 192 GB
/// allocation), a duration no run can have, an unknown fallback, a zero iteration cap, an
/// unknown answer to a lower level's failure.
#[test]
fn check_refuses_what_run_refuses_at_the_keys_location() {
    let base = std::fs::read_to_string(repo_root().join("tasks/suture_slu.toml")).unwrap();
    let dir = temp_dir("check_refuses");
    let cases: &[(&str, &str, &str, &str)] = &[
        (
            "nan",
            r#"epsilon = "1e-4 mm""#,
            r#"epsilon = "nan mm""#,
            "`epsilon`",
        ),
        ("facets", "facets_n = 8", "facets_n = 1000000000", "≤ 256"),
        (
            "duration",
            r#"duration = "90 s""#,
            r#"duration = "1e8 s""#,
            "more than a run may have",
        ),
        (
            "duration_absurd",
            r#"duration = "90 s""#,
            r#"duration = "1e300 s""#,
            "beyond any physical time",
        ),
        (
            "duration_nan",
            r#"duration = "90 s""#,
            r#"duration = "nan s""#,
            "`duration`",
        ),
        (
            "fallback",
            r#"solver = "auto""#,
            "solver = \"auto\"\nfallback = \"osqp\"",
            "unknown fallback",
        ),
        (
            "iterations",
            r#"solver = "auto""#,
            "solver = \"auto\"\nmax_iterations = 0",
            "`max_iterations`",
        ),
        (
            "lower_level_failure",
            r#"solver = "auto""#,
            "solver = \"auto\"\nlower_level_failure = \"skip\"",
            "one of: keep_above, hold",
        ),
    ];
    for (name, from, to, says) in cases {
        assert!(base.contains(from), "{name}: the scene changed");
        let text = base.replacen(from, to, 1);
        let file = write_scene(&dir, &format!("{name}.toml"), &text);
        let line = text
            .lines()
            .position(|l| l.contains(to.lines().last().unwrap()))
            .unwrap()
            + 1;
        for cmd in ["check", "run"] {
            let (code, _, err) = run_cli(&[cmd], &file);
            assert_eq!(code, 2, "{cmd} {name}: exit {code}\n{err}");
            let loc = format!("{name}.toml:{line}:");
            assert!(
                err.contains(&loc) && err.contains(says),
                "{cmd} {name}: expected `{loc}` and `{says}` in\n{err}"
            );
            assert!(!err.contains("panicked"), "{cmd} {name}:\n{err}");
        }
    }
}

/// `fulcrum check` lists the tasks with their levels and the solvers with their fallback.
#[test]
fn check_lists_tasks_levels_and_the_fallback() {
    let (code, out, err) = run_cli(
        &["check"],
        &repo_root().join("tasks/bench/levels_3_clarabel.toml"),
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("tasks (level 0 is the highest priority):"),
        "{out}"
    );
    for (task, level) in [("suture", 0), ("lars_motion", 1), ("slu_motion", 2)] {
        assert!(
            out.lines()
                .any(|l| l.trim_start().starts_with(&format!("{task} = plugin"))
                    && l.contains(&format!("level {level},"))),
            "{task} at level {level} not listed:\n{out}"
        );
    }
    assert!(
        out.contains("3 priority level(s) (a failed lower level sends the level above's answer)"),
        "{out}"
    );
    assert!(
        out.contains("solver clarabel / clarabel / clarabel"),
        "{out}"
    );
    let (code, out, err) = run_cli(&["check"], &repo_root().join("tasks/suture_slu.toml"));
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("solver dense, fallback clarabel"), "{out}");
}

/// `fulcrum check` solves tick 0 from the start state as `run` would: a floor above a
/// ceiling (two planes no state satisfies) is refused (exit 2, the refused-scene code), at
/// the first conflicting task's `[[task]]`, naming the conflicting tasks and not the task
/// that takes no part in the conflict; `run` of the same scene still starts and FAULTs
/// (engine.rs). A feasible scene says that tick 0 solved.
#[test]
fn check_solves_tick_0_and_refuses_an_infeasible_start_naming_the_conflict() {
    let dir = temp_dir("check_tick0");
    let text = "# a floor above a ceiling\n\
        [[robot]]\nplugin = \"lars\"\n[[robot]]\nplugin = \"rigid_tool\"\n\n\
        [[task]]\nplugin = \"min_motion\"\n\n\
        [[task]]\nname = \"floor\"\nplugin = \"virtual_fixture\"\n\
        parameters = { shape = \"plane\", origin = [\"0 mm\", \"0 mm\", \"-100 mm\"], normal = [0, 0, 1] }\n\n\
        [[task]]\nname = \"ceiling\"\nplugin = \"virtual_fixture\"\n\
        parameters = { shape = \"plane\", origin = [\"0 mm\", \"0 mm\", \"-120 mm\"], normal = [0, 0, -1] }\n";
    let file = write_scene(&dir, "floor_above_ceiling.toml", text);
    let (code, out, err) = run_cli(&["check"], &file);
    assert_eq!(code, 2, "check accepted an infeasible start:\n{out}\n{err}");
    let line = text.lines().position(|l| l == "name = \"floor\"").unwrap() + 1;
    assert!(
        err.contains(&format!("floor_above_ceiling.toml:{line}:")),
        "not located at the `floor` task (line {line}):\n{err}"
    );
    assert!(err.contains("tick 0"), "{err}");
    assert!(
        err.contains("conflicting tasks: `floor`, `ceiling`"),
        "the conflict is not named:\n{err}"
    );
    assert!(!err.contains("min_motion`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // The fixture of the engine's test too.
    let (code, _, err) = run_cli(
        &["check"],
        &repo_root().join("tests/scenes/conflicting_fixtures.toml"),
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("conflicting tasks: `beyond_20mm`, `below_10mm`"),
        "{err}"
    );
    // A scene whose start is feasible: tick 0 solved, said.
    let (code, out, err) = run_cli(&["check"], &repo_root().join("tasks/suture_slu.toml"));
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("tick 0 (from the scene's start state): solved"),
        "{out}"
    );
}

/// `fulcrum check` warns of a task that contributes no rows at all (exit still 0): here
/// `joint_speed` on a chain whose actuators have no speed limits, which adds nothing to
/// the QP, silently until now.
#[test]
fn check_warns_of_a_task_that_contributes_no_rows() {
    let dir = temp_dir("check_idle_task");
    let text = "[[robot]]\nplugin = \"lars\"\n[[robot]]\nplugin = \"rigid_tool\"\n\n\
        [[task]]\nplugin = \"min_motion\"\n\n\
        [[task]]\nname = \"speed\"\nplugin = \"joint_speed\"\n";
    let file = write_scene(&dir, "idle_task.toml", text);
    let (code, out, err) = run_cli(&["check"], &file);
    assert_eq!(code, 0, "{out}\n{err}");
    let said = format!("{out}{err}");
    let warning = said
        .lines()
        .find(|l| l.contains("warning") && l.contains("task `speed`"))
        .unwrap_or_else(|| panic!("no warning for `speed`:\n{said}"));
    assert!(
        warning.contains("contributes no rows")
            && warning.contains("no objective rows, no inequality rows, no cones, no bounds"),
        "{warning}"
    );
    assert!(
        !said.contains("task `min_motion`: contributes"),
        "min_motion has rows:\n{said}"
    );
    // With actuator limits (the SLU's backbones), joint_speed has rows: no warning.
    let (code, out, err) = run_cli(&["check"], &repo_root().join("tasks/suture_slu.toml"));
    assert_eq!(code, 0, "{err}");
    assert!(
        !format!("{out}{err}").contains("contributes no rows"),
        "{out}{err}"
    );
}
