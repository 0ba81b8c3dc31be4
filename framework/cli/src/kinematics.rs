//! `fulcrum kinematics SCENE`: a frame's pose and world Jacobian at a state, and
//! `--check`, every frame's Jacobian against central finite differences
//! ([`fulcrum_core::jacobian_check`]).

use fulcrum_core::jacobian_check::{check_jacobians, random_states, STEP};
use fulcrum_host::assemble::{fmt_coord, parse_coord_value};
use fulcrum_host::Assembled;
use fulcrum_lifecycle::outln;
use serde_json::json;

/// Largest relative error `--check` accepts: far above the differences' own error
/// (≈ 1e-10, see the check's module), far below any real mistake in a Jacobian.
pub const CHECK_TOLERANCE: f64 = 1e-6;
/// Random states `--check` adds to the start state.
const CHECK_STATES: usize = 20;
/// Their seed: the same states on every machine.
const CHECK_SEED: u64 = 0x5eed_f1c7;

/// The command's options.
pub struct Options {
    pub state: Option<String>,
    pub frame: String,
    pub json: bool,
    pub check: bool,
}

/// Runs the command; its exit code (1: a Jacobian failed the check).
pub fn cmd_kinematics(mut a: Assembled, o: Options) -> Result<u8, String> {
    let q = state(&a, o.state.as_deref())?;
    if o.check {
        return check(&mut a, q, o.json);
    }
    let Some(f) = a.chain.frame_index(&o.frame) else {
        let names: Vec<&str> = a.chain.frames().iter().map(|f| f.name.as_str()).collect();
        return Err(format!(
            "--frame {}: no such frame; one of: {}",
            o.frame,
            names.join(", ")
        ));
    };
    a.chain.ask_frame(f);
    a.chain.evaluate(&q).map_err(|e| e.to_string())?;
    if o.json {
        print_json(&a, &q, f)
    } else {
        print_text(&a, &q, f);
        Ok(0)
    }
}

/// The state `--state` gives, or the scene's start.
fn state(a: &Assembled, text: Option<&str>) -> Result<Vec<f64>, String> {
    let Some(text) = text else {
        return Ok(a.start.clone());
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != a.chain.dof() {
        let names: Vec<&str> = a.chain.joints().iter().map(|j| j.name.as_str()).collect();
        return Err(format!(
            "--state has {} values, the chain has {} joints ({})",
            parts.len(),
            a.chain.dof(),
            names.join(", ")
        ));
    }
    parts
        .iter()
        .zip(a.chain.joints())
        .map(|(p, j)| parse_coord_value(p, j))
        .collect()
}

fn rows_of(a: &Assembled, f: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, [f64; 3]) {
    let pose = a.chain.pose(f);
    let p = pose.translation.vector;
    let r = pose.rotation.matrix();
    let jac = a.chain.jacobian(f);
    let rows = (0..6)
        .map(|i| (0..a.chain.dof()).map(|c| jac[(i, c)]).collect())
        .collect();
    let rot = (0..3)
        .map(|i| (0..3).map(|c| r[(i, c)]).collect())
        .collect();
    (rows, rot, [p.x, p.y, p.z])
}

fn print_json(a: &Assembled, q: &[f64], f: usize) -> Result<u8, String> {
    let (rows, rot, p) = rows_of(a, f);
    let act: Vec<f64> = a.chain.actuator_values().iter().copied().collect();
    let tools: Vec<serde_json::Value> = a
        .chain
        .tools()
        .iter()
        .map(|&t| {
            let (rows, rot, p) = rows_of(a, t);
            let frame = &a.chain.frames()[t].name;
            json!({
                "name": frame.strip_suffix(".tool").unwrap_or(frame),
                "frame": frame,
                "position": p,
                "rotation": rot,
                "jacobian": rows,
            })
        })
        .collect();
    let out = json!({
        "frame": a.chain.frames()[f].name,
        "tools": tools,
        "joints": a.chain.joints().iter().map(|j| j.name.clone()).collect::<Vec<_>>(),
        "state": q,
        "position": p,
        "rotation": rot,
        "jacobian": rows,
        "actuators": act,
        "actuator_names": a.chain.actuators().iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
        "robots": a.robots.iter().map(|r| json!({
            "name": r.name,
            "plugin": r.plugin,
            "parameters": r.parameters.iter().map(|(s, v)| (s.name.clone(), fulcrum_report::param_json(v))).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "units": {
            "state": a.chain.joints().iter().map(|j| j.motion.unit()).collect::<Vec<_>>(),
            "position": "m",
            "rotation": "1 (R_world_frame, row-major)",
            "jacobian": "world-frame twist [v (m/s); omega (rad/s)] of the frame's origin per unit joint rate (m/s or rad/s)",
            "actuators": a.chain.actuators().iter().map(|c| c.motion.unit()).collect::<Vec<_>>(),
        },
    });
    outln!(
        "{}",
        serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
    );
    Ok(0)
}

fn print_text(a: &Assembled, q: &[f64], f: usize) {
    let (rows, rot, p) = rows_of(a, f);
    let name = &a.chain.frames()[f].name;
    outln!("state:");
    for (j, v) in a.chain.joints().iter().zip(q) {
        outln!("  {:<10} {}", j.name, fmt_coord(*v, j.motion));
    }
    outln!(
        "{name} position (world, m): [{:.9}, {:.9}, {:.9}]",
        p[0],
        p[1],
        p[2]
    );
    outln!("{name} rotation R_world_{name}:");
    for row in &rot {
        outln!("  [{:>12.9} {:>12.9} {:>12.9}]", row[0], row[1], row[2]);
    }
    let names: Vec<&str> = a.chain.joints().iter().map(|j| j.name.as_str()).collect();
    outln!(
        "Jacobian of {name} (world frame, rows [v; ω], columns {}):",
        names.join(" ")
    );
    for row in &rows {
        let cells: Vec<String> = row.iter().map(|x| format!("{x:>11.6}")).collect();
        outln!("  {}", cells.join(" "));
    }
    let act: Vec<f64> = a.chain.actuator_values().iter().copied().collect();
    if !act.is_empty() {
        outln!("actuators:");
        for (c, v) in a.chain.actuators().iter().zip(&act) {
            outln!("  {:<10} {}", c.name, fmt_coord(*v, c.motion));
        }
    }
}

fn frame_names(a: &Assembled) -> Vec<String> {
    a.chain.frames().iter().map(|f| f.name.clone()).collect()
}

/// `--check`: every frame at `q` and at [`CHECK_STATES`] random states.
fn check(a: &mut Assembled, q: Vec<f64>, json_out: bool) -> Result<u8, String> {
    let mut states = vec![q];
    states.extend(random_states(&a.chain, CHECK_STATES, CHECK_SEED));
    let checks = check_jacobians(&mut a.chain, &states).map_err(|e| e.to_string())?;
    let worst = checks.iter().map(|c| c.error).fold(0.0f64, |m: f64, e| {
        if e.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(e)
        }
    });
    let pass = worst <= CHECK_TOLERANCE;
    let rows = ["vx", "vy", "vz", "wx", "wy", "wz"];
    if json_out {
        let out = json!({
            "states": states.len(),
            "step": STEP,
            "tolerance": CHECK_TOLERANCE,
            "pass": pass,
            "worst": if worst.is_nan() { None } else { Some(worst) },
            "frames": checks.iter().zip(frame_names(a)).map(|(c, name)| json!({
                "frame": name,
                "error": if c.error.is_nan() { None } else { Some(c.error) },
                "state": c.worst_state,
                "row": rows[c.worst_entry.0],
                "joint": a.chain.joints().get(c.worst_entry.1).map(|j| j.name.clone()),
            })).collect::<Vec<_>>(),
        });
        outln!(
            "{}",
            serde_json::to_string_pretty(&out).map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "Jacobians against central differences (h = {STEP:e}) at {} states (the start and {CHECK_STATES} random within the limits); error relative to the largest entry (at least 1):",
            states.len()
        );
        for (c, name) in checks.iter().zip(frame_names(a)) {
            let joint = a
                .chain
                .joints()
                .get(c.worst_entry.1)
                .map_or("-", |j| j.name.as_str());
            outln!(
                "  {:<24} {:>10.3e}  (worst: {} by joint {joint}, state {})",
                name,
                c.error,
                rows[c.worst_entry.0],
                c.worst_state
            );
        }
        outln!(
            "worst {worst:.3e}: {}",
            if pass {
                format!("within {CHECK_TOLERANCE:e}")
            } else {
                format!("FAILS the check (over {CHECK_TOLERANCE:e}): a Jacobian does not match its kinematics")
            }
        );
    }
    Ok(if pass { 0 } else { 1 })
}
