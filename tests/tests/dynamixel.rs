//! The swap of README's "swap a backend": `tasks/suture_slu_dynamixel.toml` (which differs
//! from `tasks/suture_slu_servo.toml` only in its backend table) run end to end by the
//! `fulcrum` binary against an emulated Dynamixel Protocol 2.0 bus on a pseudo-terminal:
//! eight XL430-like servos that follow their goals at a finite speed.

use std::process::Command;
use std::time::Duration;

use fulcrum_dxl_emulator::{Emulator, EmulatorHandle, ServoConfig};
use fulcrum_tests::{csv_column as column, fulcrum_bin, repo_root, temp_dir};
use serde_json::Value;

const SYNC_READ: u8 = 0x82;
const SYNC_WRITE: u8 = 0x83;

/// Runs `tasks/suture_slu_dynamixel.toml`, edited by `edit`, for 2 s against eight emulated
/// servos that power on at 2048 ticks (0°) except θL (ID 7) at `theta_l_ticks`; returns the
/// summary, the trajectory CSV and the bus.
fn run_on_bus(
    name: &str,
    theta_l_ticks: i32,
    edit: impl Fn(String) -> String,
) -> (Value, String, EmulatorHandle) {
    let servos: Vec<ServoConfig> = (1..=8u8)
        .map(|id| ServoConfig::xl430(id).position(if id == 7 { theta_l_ticks } else { 2048 }))
        .collect();
    let (bus, port) = Emulator::spawn(servos).expect("emulated bus on a pty");
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_dynamixel.toml"))
        .unwrap()
        .replace("/dev/ttyUSB0", &port.display().to_string())
        // The test machine is not real time (parallel tests stall the servo thread for
        // 20 ms and more): the overrun watchdog would fault the run for the machine's sake.
        .replace("overruns_to_fault = 25", "overruns_to_fault = 1000000");
    let dir = temp_dir(name);
    let scene = dir.join("suture_slu_dynamixel.toml");
    std::fs::write(&scene, edit(text)).unwrap();
    let out = dir.join("run");
    let o = Command::new(fulcrum_bin())
        .args(["run", "--no-plots", "--duration", "2s", "--out"])
        .arg(&out)
        .arg(&scene)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    (s, csv, bus)
}

#[test]
fn the_dynamixel_scene_runs_against_an_emulated_bus() {
    // The SLU's θL (ID 7) powers on at 45° (2048 + 4096·45/360 ticks), as in the scene.
    let (s, csv, bus) = run_on_bus("dynamixel_scene", 2560, |t| t);
    assert_eq!(s["backend"]["plugin"], "dynamixel");
    assert_eq!(s["backend"]["command_mode"], "Position");
    assert_eq!(s["operating_state"], "ENABLED", "{}", s["fault"]);
    assert_eq!(s["status_counts"]["solved"], 200);
    // One sync read and one sync write per servo cycle went over the bus.
    let st = bus.stats();
    assert!(
        st.count(SYNC_READ) >= 2000 && st.count(SYNC_WRITE) >= 2000,
        "{} reads, {} writes",
        st.count(SYNC_READ),
        st.count(SYNC_WRITE)
    );
    assert_eq!(st.bad_crc, 0);
    // The servos turned: θ6 (ID 6) and δ (ID 8) about 2° in 2 s (one tick = 0.088°).
    let last = *column(&csv, "measured_delta").last().unwrap();
    assert!(
        (last.to_degrees() - 1.99).abs() < 0.2,
        "δ measured {} deg",
        last.to_degrees()
    );
    // Torque is off again after the run (deactivate).
    assert!(bus.wait_until(Duration::from_secs(2), |b| (1..=8)
        .all(|id| b.torque_enabled(id) == Some(false))));
}

/// Issue 9: the servos at their power-on position put θL at 0, its lower limit, so its rate
/// bound is exactly 0 from the first tick. With the dense solver and no fallback (a failed
/// solve is a failed tick, three in a row a FAULT) the run stays ENABLED, every tick is
/// solved, and θL is never commanded below its limit.
#[test]
fn the_dynamixel_scene_started_at_the_lower_theta_l_limit_runs_with_the_dense_solver() {
    let (s, csv, bus) = run_on_bus("dynamixel_at_limit", 2048, |t| {
        let t = t.replace(
            r#"start = { theta_l = "45 deg""#,
            r#"start = { theta_l = "0 deg""#,
        );
        assert!(t.contains(r#"theta_l = "0 deg""#), "the scene changed");
        fulcrum_tests::with_optimizer_lines(
            &t.replacen("solver = \"auto\"\n", "", 1),
            "solver = \"dense\"\nfallback = \"none\"",
        )
    });
    assert_eq!(s["operating_state"], "ENABLED", "{}", s["fault"]);
    assert_eq!(s["solver"], "dense");
    assert_eq!(s["status_counts"]["solved"], 200, "{}", s["status_counts"]);
    let lowest = column(&csv, "theta_l")
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest >= -1e-9,
        "θL commanded to {lowest} rad, below its limit 0"
    );
    assert!(bus.wait_until(Duration::from_secs(2), |b| (1..=8)
        .all(|id| b.torque_enabled(id) == Some(false))));
}
