//! The swap of README's "swap a backend": `tasks/suture_slu_dynamixel.toml` (which differs
//! from `tasks/suture_slu_servo.toml` only in its backend table) run end to end by the
//! `fulcrum` binary against an emulated Dynamixel Protocol 2.0 bus on a pseudo-terminal:
//! eight XL430-like servos that follow their goals at a finite speed.

use std::process::Command;
use std::time::Duration;

use fulcrum_dxl_emulator::{Emulator, EmulatorHandle, ServoConfig};
use fulcrum_tests::realtime::{
    assert_every_tick_logged, is_timing_fault, run_sized, with_timeouts,
};
use fulcrum_tests::{csv_column as column, fulcrum_bin, repo_root, temp_dir};
use serde_json::Value;

const SYNC_READ: u8 = 0x82;
const SYNC_WRITE: u8 = 0x83;

/// Runs `tasks/suture_slu_dynamixel.toml`, edited by `edit`, for 2 s against eight emulated
/// servos that power on at 2048 ticks (0°) except θL (ID 7) at `theta_l_ticks`; returns the
/// summary, the trajectory CSV and the bus. Every watchdog of the scene is on, with its
/// time-outs sized from the jitter this machine shows (`fulcrum_tests::realtime`).
fn run_on_bus(
    name: &str,
    theta_l_ticks: i32,
    edit: impl Fn(String) -> String,
) -> (Value, String, EmulatorHandle) {
    let dir = temp_dir(name);
    let mut attempt = 0;
    let mut last = None;
    let (s, _) = run_sized(|timeouts| {
        attempt += 1;
        let servos: Vec<ServoConfig> = (1..=8u8)
            .map(|id| ServoConfig::xl430(id).position(if id == 7 { theta_l_ticks } else { 2048 }))
            .collect();
        let (bus, port) = Emulator::spawn(servos).expect("emulated bus on a pty");
        let text = std::fs::read_to_string(repo_root().join("tasks/suture_slu_dynamixel.toml"))
            .unwrap()
            .replace("/dev/ttyUSB0", &port.display().to_string());
        let scene = dir.join(format!("suture_slu_dynamixel{attempt}.toml"));
        std::fs::write(&scene, with_timeouts(&edit(text), timeouts)).unwrap();
        let out = dir.join(format!("run{attempt}"));
        let o = Command::new(fulcrum_bin())
            .args(["run", "--no-plots", "--duration", "2s", "--out"])
            .arg(&out)
            .arg(&scene)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        let s: Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("summary.json"))
                .unwrap_or_else(|e| panic!("no summary ({e}): {stdout}")),
        )
        .unwrap();
        // A timing fault exits 3 and may be retried; anything else must succeed.
        assert!(
            o.status.success() || is_timing_fault(&s),
            "{stdout}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let stall = bus.max_stall().as_secs_f64();
        last = Some((csv, bus));
        (s, stall)
    });
    let (csv, bus) = last.expect("one attempt ran");
    (s, csv, bus)
}

#[test]
fn the_dynamixel_scene_runs_against_an_emulated_bus() {
    // The SLU's θL (ID 7) powers on at 45° (2048 + 4096·45/360 ticks), as in the scene.
    let (s, csv, bus) = run_on_bus("dynamixel_scene", 2560, |t| t);
    assert_eq!(s["backend"]["plugin"], "dynamixel");
    assert_eq!(s["backend"]["command_mode"], "Position");
    assert_eq!(s["operating_state"], "ENABLED", "{}", s["fault"]);
    assert_every_tick_logged(&s, &csv, 200);
    // One sync read and one sync write per servo cycle went over the bus, and a cycle
    // ran in every 1 ms period but those a stall of the machine made it skip (counted as
    // `missed`, never run late in a burst).
    let servo = s["loops"]
        .as_array()
        .and_then(|l| l.iter().find(|l| l["loop"] == "servo"))
        .expect("servo loop stats");
    let cycles = servo["cycles"].as_u64().unwrap();
    let missed = servo["missed"].as_u64().unwrap();
    assert!(cycles + missed >= 1999, "{servo}");
    let st = bus.stats();
    assert!(
        st.count(SYNC_READ) >= cycles && st.count(SYNC_WRITE) >= cycles,
        "{} reads, {} writes in {cycles} cycles",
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
    assert_every_tick_logged(&s, &csv, 200);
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
