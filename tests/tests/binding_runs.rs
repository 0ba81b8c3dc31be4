//! Binding runs (issue 9, item 3): every kinematic scene of `tasks/` driven into each joint
//! limit it moves towards, with both solvers and no fallback, so that a failed solve is a
//! failed tick and not a rescue.
//!
//! For each scene a free run of [`SECONDS`] finds the joints that move and their direction;
//! then, joint by joint, the limit on the side it moves to is put halfway along that motion
//! (the other limit unchanged) and the scene is run again with `--solver dense` and with
//! `--solver clarabel`. Each run must solve every tick; the joint must reach its new limit
//! (within [`REACH`]) and never pass it (by more than [`EXCEED`], SI: m or rad); the
//! task must go on with the remaining freedom (the suture's rotation at least
//! [`GOES_ON`] of the free run's); and the suture centre's drift must stay within the facet
//! polytope, `ε / (cos(π/n)·cos(π/2m))` (the circumscribed bound of the n × m facets
//! around the ε sphere), plus the run's largest one-tick linearization error (the
//! constraint holds the linearized prediction; the CSV's `suture.linearization_error`).
//!
//! The second test replays the long runs the issue reported failing: `suture_slu` and
//! `channel_slu` (400 s; suture_slu 450 s) with the dense solver and no fallback (θ6 reaches its 360° limit
//! at t = 360 s; the channel's joints reach theirs), every tick solved, no joint past its
//! limit.
//!
//! The servo and Dynamixel scenes share their robots and tasks with `suture_slu` (the
//! differential harness covers their QPs); their runtime paths are tested in runtime.rs and
//! dynamixel.rs.

use std::path::Path;

use fulcrum_tests::{repo_root, run_scene, temp_dir, with_optimizer_lines};
use serde_json::Value;

/// The scenes whose joint limits are written in the file (`channel_slu` takes its robots'
/// default limits: its own test below writes them out, then moves them one by one).
const SCENES: [&str; 2] = ["suture_slu", "suture_rigid"];
/// Run length, s: long enough that the halfway limit binds for half the run.
const SECONDS: f64 = 6.0;
/// A joint moving less than this (SI) in the free run is not driven into a limit.
const MOVES: f64 = 1e-6;
/// How close to its limit the joint must come.
const REACH: f64 = 1e-9;
/// How far past its limit it may go: the brief's 1e-9 in SI.
const EXCEED: f64 = 1e-9;
/// The fraction of the free run's rotation the limited run must still make. The limit sits
/// halfway along the joint's motion, so a task that stopped when it bound would show about
/// half (a 6-DoF rigid tool losing a joint slows down: 0.75 is measured; the SLU scenes
/// keep 0.96 or more).
const GOES_ON: f64 = 0.6;

/// The trajectory's joint columns: name → values per tick (SI).
fn joints(out: &Path, names: &[String]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(out.join("trajectory.csv")).expect("trajectory.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .unwrap_or_else(|| panic!("no column {n} in {header:?}"))
        })
        .collect();
    let mut v = vec![Vec::new(); names.len()];
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        for (k, &c) in cols.iter().enumerate() {
            v[k].push(f[c].parse::<f64>().expect("number"));
        }
    }
    v
}

/// The scene text with `joint`'s lower or upper limit replaced by `value` (SI).
fn with_limit(text: &str, joint: &str, upper: bool, value: f64, unit: &str) -> String {
    let key = if upper { "upper" } else { "lower" };
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.starts_with(&format!("{joint} = {{")) {
                let start = l.find(&format!("{key} = \"")).expect("limit key") + key.len() + 4;
                let end = start + l[start..].find('"').expect("closing quote");
                done = true;
                format!("{}{value:e} {unit}{}", &l[..start], &l[end..])
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "no limits line for {joint}");
    out.join("\n") + "\n"
}

/// The facet polytope's bound, m, from the scene's suture parameters.
fn polytope_bound(text: &str) -> f64 {
    let grab = |key: &str| -> String {
        let at = text
            .find(&format!("{key} = "))
            .unwrap_or_else(|| panic!("no {key}"))
            + key.len()
            + 3;
        text[at..]
            .split([',', ' ', '}'])
            .next()
            .unwrap()
            .trim_matches('"')
            .to_string()
    };
    let eps_line = grab("epsilon");
    let eps_mm: f64 = eps_line.parse().expect("epsilon in mm");
    assert!(
        text.contains(&format!("epsilon = \"{eps_line} mm\"")),
        "epsilon not in mm"
    );
    let n: f64 = grab("facets_n").parse().unwrap();
    let m: f64 = grab("facets_m").parse().unwrap();
    let pi = std::f64::consts::PI;
    eps_mm * 1e-3 / ((pi / n).cos() * (pi / (2.0 * m)).cos())
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: {v}"))
}

#[test]
fn every_scene_driven_into_each_joint_limit_with_both_solvers() {
    let duration = format!("{SECONDS}s");
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for scene in SCENES {
        let path = repo_root().join(format!("tasks/{scene}.toml"));
        let text = std::fs::read_to_string(&path).expect("scene");
        let dir = temp_dir(&format!("binding-{scene}"));
        let free_out = dir.join("free");
        let free: Value = serde_json::from_str(&run_scene(
            &path,
            &free_out,
            &["--duration", &duration, "--solver", "dense"],
        ))
        .unwrap();
        let units = free["joint_units"].as_object().expect("joint_units");
        let names: Vec<String> = units.keys().cloned().collect();
        let traj = joints(&free_out, &names);
        // A summary without the rotation fails here: read as 0 it made the check below
        // (`rotation < GOES_ON · free`) pass whatever the limited run did.
        let free_rotation = num(&free["rotation_deg"], "rotation_deg");
        assert!(
            free_rotation > 1.0,
            "{scene}: the free run turned the suture only {free_rotation}°"
        );
        let bound = polytope_bound(&text);
        let mut driven = 0;
        for (k, name) in names.iter().enumerate() {
            let (first, last) = (traj[k][0], *traj[k].last().unwrap());
            if (last - first).abs() < MOVES || !text.contains(&format!("\n{name} = {{")) {
                continue;
            }
            driven += 1;
            let upper = last > first;
            let limit = first + 0.5 * (last - first);
            // SI in the scene text: m or rad.
            let unit = if units[name] == "m" { "m" } else { "rad" };
            let limited = with_limit(&text, name, upper, limit, unit);
            for solver in ["dense", "clarabel"] {
                let here = format!(
                    "{scene}: {name} {} limit {limit:.6e} {unit}, {solver}",
                    if upper { "upper" } else { "lower" }
                );
                let scene_file = dir.join(format!("{name}-{solver}.toml"));
                let body = with_optimizer_lines(&limited, "fallback = \"none\"");
                std::fs::write(&scene_file, body).unwrap();
                let out = dir.join(format!("{name}-{solver}"));
                let s: Value = serde_json::from_str(&run_scene(
                    &scene_file,
                    &out,
                    &["--duration", &duration, "--solver", solver],
                ))
                .unwrap();
                let ticks = num(&s["ticks"], "ticks");
                let solved = s["status_counts"]["solved"].as_f64().unwrap_or(0.0);
                let q = &joints(&out, std::slice::from_ref(name))[0];
                let past = q
                    .iter()
                    .map(|v| if upper { v - limit } else { limit - v })
                    .fold(f64::NEG_INFINITY, f64::max);
                let gap = q
                    .iter()
                    .map(|v| (v - limit).abs())
                    .fold(f64::INFINITY, f64::min);
                let rotation = num(&s["rotation_deg"], "rotation_deg");
                let drift = num(&s["max_drift_m"], "max_drift_m");
                let lin = joints(&out, &["suture.linearization_error".to_string()])[0]
                    .iter()
                    .fold(0.0f64, |a, &v| a.max(v.abs()));
                report.push(format!(
                    "{here}: solved {solved}/{ticks}, closest {gap:.1e}, past {past:.1e}, rotation {rotation:.3}° (free {free_rotation:.3}°), drift {drift:.4e} m (polytope {bound:.4e} + linearization {lin:.1e})"
                ));
                if solved != ticks {
                    failures.push(format!(
                        "{here}: {solved} of {ticks} ticks solved: {}",
                        s["first_failure"]
                    ));
                }
                if gap > REACH {
                    failures.push(format!(
                        "{here}: never reached its limit (closest {gap:.3e})"
                    ));
                }
                if past > EXCEED {
                    failures.push(format!("{here}: passed its limit by {past:.3e}"));
                }
                if rotation < GOES_ON * free_rotation {
                    failures.push(format!(
                        "{here}: the task stopped: rotation {rotation:.3}° against {free_rotation:.3}° free"
                    ));
                }
                if drift > bound + lin {
                    failures.push(format!(
                        "{here}: drift {drift:.4e} m outside the polytope {bound:.4e} m + linearization {lin:.1e} m"
                    ));
                }
            }
        }
        assert!(driven > 0, "{scene}: no joint moves in {SECONDS} s");
    }
    println!("{}", report.join("\n"));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_long_runs_of_the_issue_solve_every_tick_with_the_dense_solver() {
    long_runs("dense");
}

/// The same long runs with clarabel (about 65 s each in a debug build, so not in CI:
/// `cargo test -p fulcrum-tests --test binding_runs -- --ignored`). Measured 2026-12-17 in a
/// release build: suture_slu 450 s, 45,000 ticks solved, θ6 at its 360° limit with 0.0 past
/// it, 37 s wall; channel_slu 400 s, 40,000 ticks solved, 44 s; no row-check refusal.
#[test]
#[ignore = "long: about 65 s per scene in a debug build; figures in the doc comment and docs/dense-qp.md"]
fn the_long_runs_of_the_issue_solve_every_tick_with_clarabel() {
    long_runs("clarabel");
}

fn long_runs(solver: &str) {
    // suture_slu runs past t = 441.94 s, where θ5, θ6, θL and δ are all pinned at limits
    // and the answer is of rounding size against rows whose right-hand sides are too: the
    // row check refused the dense answer there until its scale had a rounding floor
    // (docs/dense-qp.md, "Open findings").
    for (scene, joint, limit, duration) in [
        ("suture_slu", "theta6", 2.0 * std::f64::consts::TAU, "450s"),
        ("channel_slu", "", 0.0, "400s"),
    ] {
        let path = repo_root().join(format!("tasks/{scene}.toml"));
        let text = std::fs::read_to_string(&path).expect("scene");
        let dir = temp_dir(&format!("long-{scene}-{solver}"));
        let file = dir.join("scene.toml");
        std::fs::write(&file, with_optimizer_lines(&text, "fallback = \"none\"")).unwrap();
        let out = dir.join("out");
        let s: Value = serde_json::from_str(&run_scene(
            &file,
            &out,
            &["--duration", duration, "--solver", solver],
        ))
        .unwrap();
        let ticks = num(&s["ticks"], "ticks");
        assert_eq!(
            s["status_counts"]["solved"].as_f64(),
            Some(ticks),
            "{scene}: {} / first failure {}",
            s["status_counts"],
            s["first_failure"]
        );
        if !joint.is_empty() {
            // θ6's limit is ±360°: the joint reaches it and stays on it.
            let q = &joints(&out, &[joint.to_string()])[0];
            let top = q.iter().fold(f64::NEG_INFINITY, |a, &v| a.max(v.abs()));
            let half = limit / 2.0;
            assert!(
                top <= half + EXCEED,
                "{scene}: {joint} reached {top} past {half}"
            );
            assert!(
                (top - half).abs() <= REACH,
                "{scene}: {joint} peaked at {top}, limit {half}"
            );
            println!(
                "{scene}: {ticks} ticks solved, {joint} peaks at {top:.12} rad (limit {half:.12})"
            );
        } else {
            println!("{scene}: {ticks} ticks solved");
        }
    }
}

/// A scene's text with every joint's limits written out as the robot plugins give them
/// (a `[robot.limits]` table closing each `[[robot]]` block), so that one of them can be
/// moved by [`with_limit`]. For scenes that take their robots' defaults.
fn with_explicit_limits(name: &str, text: &str) -> String {
    let built = fulcrum_tests::build_text(name, text).expect("the scene builds");
    let chain = built.controller.chain();
    let tables: Vec<String> = (0..chain.links().len())
        .map(|i| {
            let mut t = String::from("[robot.limits]\n");
            for j in &chain.joints()[chain.link_joint_range(i)] {
                let unit = match j.motion {
                    fulcrum_core::Motion::Linear => "m",
                    fulcrum_core::Motion::Angular => "rad",
                };
                t.push_str(&format!(
                    "{} = {{ lower = \"{:e} {unit}\", upper = \"{:e} {unit}\" }}\n",
                    j.name, j.lower, j.upper
                ));
            }
            t
        })
        .collect();
    let mut out = String::new();
    let (mut robot, mut inside) = (0usize, false);
    for line in text.lines() {
        let header = line.starts_with('[');
        if header && inside {
            out.push_str(&tables[robot]);
            out.push('\n');
            robot += 1;
            inside = false;
        }
        if line.starts_with("[[robot]]") {
            assert!(
                !text.contains("[robot.limits]"),
                "{name} writes limits already"
            );
            inside = true;
        }
        out.push_str(line);
        out.push('\n');
    }
    assert_eq!(
        robot,
        tables.len(),
        "{name}: a [[robot]] block without a table after it"
    );
    out
}

/// `channel_slu` (which takes its robots' default limits) driven into each joint limit it
/// moves towards, as the suture scenes are above: the limit put halfway along the joint's
/// free motion, both solvers, no fallback. Every tick solves; the joint reaches its limit
/// (within [`REACH`]) and never passes it (by [`EXCEED`]); the reach goes on with the
/// remaining freedom (the gripper's displacement at least [`GOES_ON`] of the free run's);
/// the throat and the forbidden sphere hold (their distances ≥ −1.5e-7 m: one tick's
/// curvature error, tests/tests/teleop.rs).
#[test]
fn channel_slu_driven_into_each_joint_limit_with_both_solvers() {
    const FIXTURE_TOL: f64 = 1.5e-7;
    let duration = format!("{SECONDS}s");
    let path = repo_root().join("tasks/channel_slu.toml");
    let text = with_explicit_limits(
        "channel_slu",
        &std::fs::read_to_string(&path).expect("scene"),
    );
    let dir = temp_dir("binding-channel_slu");
    let free_file = dir.join("free.toml");
    std::fs::write(&free_file, &text).unwrap();
    let free: Value = serde_json::from_str(&run_scene(
        &free_file,
        &dir.join("free"),
        &["--duration", &duration, "--solver", "dense"],
    ))
    .unwrap();
    let units = free["joint_units"].as_object().expect("joint_units");
    let names: Vec<String> = units.keys().cloned().collect();
    let traj = joints(&dir.join("free"), &names);
    // The reach: how far the gripper got from its start (the trajectory's `drift`; the
    // summary's suture figures are null in a scene without a suture task).
    let reach_of = |out: &Path| {
        joints(out, &["drift".to_string()])[0]
            .iter()
            .fold(0.0f64, |a, &v| a.max(v))
    };
    let free_reach = reach_of(&dir.join("free"));
    let (mut report, mut failures, mut driven) = (Vec::new(), Vec::new(), 0);
    for (k, name) in names.iter().enumerate() {
        let (first, last) = (traj[k][0], *traj[k].last().unwrap());
        if (last - first).abs() < MOVES {
            continue;
        }
        driven += 1;
        let upper = last > first;
        let limit = first + 0.5 * (last - first);
        let unit = if units[name] == "m" { "m" } else { "rad" };
        let limited = with_limit(&text, name, upper, limit, unit);
        for solver in ["dense", "clarabel"] {
            let here = format!(
                "channel_slu: {name} {} limit {limit:.6e} {unit}, {solver}",
                if upper { "upper" } else { "lower" }
            );
            let scene_file = dir.join(format!("{name}-{solver}.toml"));
            std::fs::write(
                &scene_file,
                with_optimizer_lines(&limited, "fallback = \"none\""),
            )
            .unwrap();
            let out = dir.join(format!("{name}-{solver}"));
            let s: Value = serde_json::from_str(&run_scene(
                &scene_file,
                &out,
                &["--duration", &duration, "--solver", solver],
            ))
            .unwrap();
            let ticks = num(&s["ticks"], "ticks");
            let solved = s["status_counts"]["solved"].as_f64().unwrap_or(0.0);
            let q = &joints(&out, std::slice::from_ref(name))[0];
            let past = q
                .iter()
                .map(|v| if upper { v - limit } else { limit - v })
                .fold(f64::NEG_INFINITY, f64::max);
            let gap = q
                .iter()
                .map(|v| (v - limit).abs())
                .fold(f64::INFINITY, f64::min);
            let reach = reach_of(&out);
            let fixtures = joints(
                &out,
                &[
                    "throat.min_distance".to_string(),
                    "lump.min_distance".to_string(),
                ],
            );
            let low = fixtures
                .iter()
                .flatten()
                .fold(f64::INFINITY, |a, &v| a.min(v));
            report.push(format!(
                "{here}: solved {solved}/{ticks}, closest {gap:.1e}, past {past:.1e}, reach {reach:.4e} m (free {free_reach:.4e}), fixtures down to {low:.2e} m"
            ));
            if solved != ticks {
                failures.push(format!(
                    "{here}: {solved} of {ticks} ticks solved: {}",
                    s["first_failure"]
                ));
            }
            if gap > REACH {
                failures.push(format!(
                    "{here}: never reached its limit (closest {gap:.3e})"
                ));
            }
            if past > EXCEED {
                failures.push(format!("{here}: passed its limit by {past:.3e}"));
            }
            if reach < GOES_ON * free_reach {
                failures.push(format!(
                    "{here}: the reach stopped: {reach:.4e} m against {free_reach:.4e} m free"
                ));
            }
            if low < -FIXTURE_TOL {
                failures.push(format!("{here}: a fixture crossed by {:.3e} m", -low));
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(driven > 0, "channel_slu: no joint moves in {SECONDS} s");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Issue 9's rigid-tool case: `tasks/suture_rigid.toml` with θ4 limited to ±20°, the whole
/// 90 s, no fallback, with each solver: every tick solved and passing the row check, θ4
/// reaching 20° (within [`REACH`]) and never past it (by [`EXCEED`]), the rotation going on
/// past where θ4 binds.
#[test]
fn the_rigid_tool_with_theta4_at_20_degrees_solves_every_tick_with_both_solvers() {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_rigid.toml"))
        .unwrap()
        .replace(
            r#"theta4 = { lower = "-80 deg", upper = "80 deg" }"#,
            r#"theta4 = { lower = "-20 deg", upper = "20 deg" }"#,
        );
    assert!(text.contains(r#"upper = "20 deg""#), "the scene changed");
    let dir = temp_dir("binding-rigid20");
    let file = dir.join("scene.toml");
    std::fs::write(&file, with_optimizer_lines(&text, "fallback = \"none\"")).unwrap();
    let limit = 20f64.to_radians();
    for solver in ["dense", "clarabel"] {
        let out = dir.join(solver);
        let s: Value =
            serde_json::from_str(&run_scene(&file, &out, &["--solver", solver])).unwrap();
        let ticks = num(&s["ticks"], "ticks");
        assert_eq!(
            s["status_counts"]["solved"].as_f64(),
            Some(ticks),
            "{solver}: {} / {}",
            s["status_counts"],
            s["first_failure"]
        );
        assert_eq!(
            s["row_check"]["ticks_refused"], 0,
            "{solver}: {}",
            s["row_check"]
        );
        let q = &joints(&out, &["theta4".to_string()])[0];
        let top = q.iter().fold(0.0f64, |a, &v| a.max(v.abs()));
        assert!(
            top <= limit + EXCEED,
            "{solver}: theta4 reached {top} past {limit}"
        );
        assert!(
            (top - limit).abs() <= REACH,
            "{solver}: theta4 peaked at {top}, limit {limit}"
        );
        let rotation = num(&s["rotation_deg"], "rotation_deg");
        println!("rigid ±20°, {solver}: {ticks} ticks solved, theta4 peak {top:.12} rad, rotation {rotation:.3}°");
        // Measured 78.741° with either solver (the dense solver stopped at 62.8° before the
        // fix of docs/dense-qp.md, "Binding bounds").
        assert!(
            rotation > 78.0,
            "{solver}: the rotation stopped at {rotation}°"
        );
    }
}
