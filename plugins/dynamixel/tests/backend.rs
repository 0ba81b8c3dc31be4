//! The backend end to end over an emulated bus on a pty: configure, activate, write, read,
//! deactivate; units against hand numbers; the error paths. The emulator runs on a manual
//! clock, so "how far did the servo get" is exact, not a matter of scheduling.

mod common;

use std::f64::consts::PI;
use std::time::{Duration, Instant};

use common::FakeChain;
use fulcrum_dxl_emulator::protocol::instruction;
use fulcrum_dxl_emulator::table::{self, hardware_error};
use fulcrum_dxl_emulator::{
    Emulator, EmulatorHandle, ServoConfig, TimeSource, VELOCITY_UNIT_TICKS_PER_S,
};
use fulcrum_plugin_api::abi::{ParamValue, PARAM_TEXT, PARAM_VECTOR};
use fulcrum_plugin_api::{
    Backend, BackendShape, CommandMode, Measurement, Motion, Params, Plugin, Space,
};
use fulcrum_plugin_dynamixel::{Config, Dynamixel};

/// One tick of a 4096-tick revolution, rad.
const TICK: f64 = 2.0 * PI / 4096.0;
/// 100 Present Velocity units (0.229 rev/min each), rad/s.
const V100: f64 = 100.0 * 0.229 * 2.0 * PI / 60.0;

/// Servos that move 100 velocity units (≈ 1563 ticks/s), on a manual clock.
fn emulator(ids: &[u8]) -> (EmulatorHandle, String) {
    let servos = ids
        .iter()
        .map(|&id| ServoConfig::xl430(id).max_speed(100.0 * VELOCITY_UNIT_TICKS_PER_S))
        .collect();
    let (emu, path) = Emulator::spawn_with(servos, TimeSource::Manual).unwrap();
    (emu, path.to_str().unwrap().to_string())
}

/// A configuration with a timeout generous enough for a loaded machine (answers over
/// the pty take microseconds; only the silent-servo test waits the timeout out).
fn config(path: &str, ids: &[u8]) -> Config {
    let mut c = Config::new(path, ids.to_vec());
    c.timeout = Duration::from_secs(1);
    c
}

struct Reading {
    position: Vec<f64>,
    velocity: Vec<f64>,
    stale: bool,
}

fn read(b: &mut Dynamixel, n: usize) -> Result<Reading, String> {
    let mut position = vec![f64::NAN; n];
    let mut velocity = vec![f64::NAN; n];
    let mut m = Measurement {
        position: &mut position,
        velocity: &mut velocity,
        stale: false,
    };
    b.read(0.0, 0.001, &mut m).map_err(|e| e.message)?;
    let stale = m.stale;
    Ok(Reading {
        position,
        velocity,
        stale,
    })
}

/// `write`, then wait until the bus has executed the SYNC WRITE (it has no answer, so
/// `write` returns before the emulator has seen it).
fn write(b: &mut Dynamixel, emu: &EmulatorHandle, command: &[f64]) {
    let before = emu.stats().packets;
    b.write(0.0, 0.001, command).unwrap();
    assert!(
        emu.wait_for_packets(before + 1, Duration::from_secs(10)),
        "the sync write reached the bus"
    );
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn configure_activate_write_read_deactivate() {
    let (emu, path) = emulator(&[1, 2, 3]);
    let chain = FakeChain::angular(&["a", "b", "c"]);
    let mut b = Dynamixel::new(config(&path, &[1, 2, 3])).unwrap();
    let shape = b.configure(&chain.view()).unwrap();
    assert_eq!(
        shape,
        BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Position,
            channels: 3,
            hardware: true,
        }
    );
    assert_eq!(b.channel_ids(), &[1, 2, 3]);
    assert_eq!(b.channel_joints(), vec![0, 1, 2]);
    assert_eq!(
        emu.torque_enabled(1),
        Some(false),
        "configure leaves torque alone"
    );

    b.activate().unwrap();
    for id in 1..=3 {
        let s = emu.servo(id).unwrap();
        assert!(s.torque_enabled, "torque on for ID {id}");
        assert_eq!(s.operating_mode, 3);
        assert_eq!(s.goal_position, s.present_position, "holds where it is");
    }
    let r = read(&mut b, 3).unwrap();
    assert!(!r.stale);
    assert_eq!(r.position, vec![0.0; 3]);
    assert_eq!(r.velocity, vec![0.0; 3]);

    let before = emu.stats();
    write(&mut b, &emu, &[0.5, -0.25, 0.0]);
    // 0.5 rad = 325.95 ticks → 2374; -0.25 rad = -162.97 ticks → 1885 (nearest tick).
    assert_eq!(emu.goal_position(1), Some(2374));
    assert_eq!(emu.goal_position(2), Some(1885));
    assert_eq!(emu.goal_position(3), Some(2048));

    // 0.1 s at 100 units ≈ 156.33 ticks of travel.
    emu.advance(Duration::from_millis(100));
    let r = read(&mut b, 3).unwrap();
    assert!(!r.stale);
    assert!(close(r.position[0], 156.0 * TICK), "{}", r.position[0]);
    assert!(close(r.position[1], -156.0 * TICK), "{}", r.position[1]);
    assert_eq!(r.position[2], 0.0);
    assert!(close(r.velocity[0], V100), "{}", r.velocity[0]);
    assert!(close(r.velocity[1], -V100), "{}", r.velocity[1]);
    assert_eq!(r.velocity[2], 0.0);

    // Long enough to arrive: within half a tick of the command, at rest.
    emu.advance(Duration::from_secs(1));
    let r = read(&mut b, 3).unwrap();
    assert!((r.position[0] - 0.5).abs() <= TICK / 2.0);
    assert!((r.position[1] + 0.25).abs() <= TICK / 2.0);
    assert!(close(r.position[0], 326.0 * TICK));
    assert_eq!(r.velocity, vec![0.0; 3]);

    // Exactly one SYNC WRITE and one SYNC READ per call, nothing else on the bus.
    let after = emu.stats();
    assert_eq!(after.packets - before.packets, 3);
    assert_eq!(
        after.count(instruction::SYNC_WRITE) - before.count(instruction::SYNC_WRITE),
        1
    );
    assert_eq!(
        after.count(instruction::SYNC_READ) - before.count(instruction::SYNC_READ),
        2
    );

    b.deactivate().unwrap();
    for id in 1..=3 {
        assert_eq!(
            emu.torque_enabled(id),
            Some(false),
            "torque off for ID {id}"
        );
    }
}

#[test]
fn unit_conversion_with_gear_ratio_offset_and_direction() {
    let servos = vec![ServoConfig::xl430(5)
        .position(3072)
        .max_speed(100.0 * VELOCITY_UNIT_TICKS_PER_S)];
    let (emu, path) = Emulator::spawn_with(servos, TimeSource::Manual).unwrap();
    let chain = FakeChain::angular(&["wrist"]);
    let mut c = config(path.to_str().unwrap(), &[5]);
    c.gear_ratio = vec![2.0];
    c.zero_offset = vec![1000.0];
    c.direction = vec![-1.0];
    let mut b = Dynamixel::new(c).unwrap();
    b.configure(&chain.view()).unwrap();

    // Reading works before activate (torque off): q = -(3072 - 1000)·(2π/4096)/2.
    let r = read(&mut b, 1).unwrap();
    assert!(
        close(r.position[0], -2072.0 * PI / 4096.0),
        "{}",
        r.position[0]
    );

    b.activate().unwrap();
    // ticks = 1000 - 0.3·2·4096/2π = 608.87 → 609.
    write(&mut b, &emu, &[0.3]);
    assert_eq!(emu.goal_position(5), Some(609));

    // Down from 3072 at 100 units for 0.1 s: 2915.67 → 2916 ticks, Present Velocity −100.
    emu.advance(Duration::from_millis(100));
    let r = read(&mut b, 1).unwrap();
    assert!(
        close(r.position[0], -1916.0 * PI / 4096.0),
        "{}",
        r.position[0]
    );
    // q̇ = -1 · (-100 units) · 0.229·2π/60 / 2.
    assert!(close(r.velocity[0], V100 / 2.0), "{}", r.velocity[0]);
}

#[test]
fn channels_in_chain_order_and_a_linear_joint() {
    let servos = vec![
        ServoConfig::xl430(7).position(2048 + 1024),
        ServoConfig::xl430(6).position(2048 - 512),
    ];
    let (_emu, path) = Emulator::spawn_with(servos, TimeSource::Manual).unwrap();
    let path = path.to_str().unwrap();
    let chain = FakeChain::new(&[("a", Motion::Angular), ("z", Motion::Linear)]);

    // ID 7 drives the lead screw (2 mm per motor revolution), ID 6 the angle.
    let mut c = config(path, &[7, 6]);
    c.joints = vec!["z".into(), "a".into()];
    c.gear_ratio = vec![2.0 * PI / 0.002, 1.0];
    let mut b = Dynamixel::new(c.clone()).unwrap();
    let shape = b.configure(&chain.view()).unwrap();
    assert_eq!(shape.channels, 2);
    assert_eq!(b.channel_ids(), &[6, 7], "channels follow the chain");
    assert_eq!(b.channel_joints(), vec![0, 1]);
    let r = read(&mut b, 2).unwrap();
    assert!(close(r.position[0], -512.0 * TICK));
    // 1024 ticks = a quarter revolution = 0.5 mm.
    assert!((r.position[1] - 0.0005).abs() < 1e-15, "{}", r.position[1]);
    drop(b);

    // A linear joint without a gear ratio is refused.
    c.gear_ratio.clear();
    let mut b = Dynamixel::new(c).unwrap();
    let e = b.configure(&chain.view()).err().unwrap().message;
    assert!(
        e.contains("`z`") && e.contains("linear") && e.contains("gear_ratio"),
        "{e}"
    );
}

#[test]
fn a_missing_id_is_named_with_the_port() {
    let (_emu, path) = emulator(&[1, 2]);
    let chain = FakeChain::angular(&["a", "b"]);
    let mut b = Dynamixel::new(config(&path, &[1, 9])).unwrap();
    let e = b.configure(&chain.view()).err().unwrap().message;
    assert!(e.contains("ID 9") && e.contains(&path), "{e}");
    assert!(e.contains("[1]"), "names the IDs that answered: {e}");
}

#[test]
fn joint_mapping_errors_name_the_joint_and_list_the_chain() {
    let (_emu, path) = emulator(&[1, 2]);
    let chain = FakeChain::angular(&["shoulder", "elbow", "wrist"]);
    let mut c = config(&path, &[1, 2]);
    c.joints = vec!["elbow".into(), "knee".into()];
    let mut b = Dynamixel::new(c).unwrap();
    let e = b.configure(&chain.view()).err().unwrap().message;
    assert!(e.contains("`knee`"), "{e}");
    assert!(e.contains("shoulder, elbow, wrist"), "{e}");

    // Without `joints`, the counts must match.
    let mut b = Dynamixel::new(config(&path, &[1, 2])).unwrap();
    let e = b.configure(&chain.view()).err().unwrap().message;
    assert!(e.contains("2 IDs") && e.contains("3 joints"), "{e}");
}

#[test]
fn a_servo_that_is_not_x_series_is_refused() {
    let servos = vec![ServoConfig::xl430(1).model(350)];
    let (_emu, path) = Emulator::spawn_with(servos, TimeSource::Manual).unwrap();
    let chain = FakeChain::angular(&["a"]);
    let mut b = Dynamixel::new(config(path.to_str().unwrap(), &[1])).unwrap();
    let e = b.configure(&chain.view()).err().unwrap().message;
    assert!(e.contains("model 350") && e.contains("ID 1"), "{e}");
    assert!(e.contains("XL430-W250 (1060)"), "{e}");
}

#[test]
fn a_hardware_error_is_a_fault_naming_the_id_and_bits() {
    let (emu, path) = emulator(&[1, 2]);
    let chain = FakeChain::angular(&["a", "b"]);
    let mut b = Dynamixel::new(config(&path, &[1, 2])).unwrap();
    b.configure(&chain.view()).unwrap();
    b.activate().unwrap();
    assert!(!read(&mut b, 2).unwrap().stale);
    assert!(emu.set_hardware_error(2, hardware_error::OVERLOAD));
    let e = read(&mut b, 2).err().unwrap();
    assert!(e.contains("ID 2"), "{e}");
    assert!(e.contains("0x20") && e.contains("overload"), "{e}");
    assert!(e.contains("joint `b`"), "{e}");
}

#[test]
fn activate_refuses_a_servo_in_error() {
    let (emu, path) = emulator(&[1, 2]);
    let chain = FakeChain::angular(&["a", "b"]);
    let mut b = Dynamixel::new(config(&path, &[1, 2])).unwrap();
    b.configure(&chain.view()).unwrap();
    emu.set_hardware_error(2, hardware_error::OVERHEATING | hardware_error::OVERLOAD);
    let e = b.activate().err().unwrap().message;
    assert!(e.contains("ID 2") && e.contains("0x24"), "{e}");
    assert!(e.contains("overheating, overload"), "{e}");
    assert_eq!(
        emu.torque_enabled(1),
        Some(false),
        "nothing left half-enabled"
    );
}

#[test]
fn a_silent_servo_makes_the_reading_stale_within_the_timeout() {
    let (emu, path) = emulator(&[1, 2]);
    let chain = FakeChain::angular(&["a", "b"]);
    let mut c = config(&path, &[1, 2]);
    let timeout = Duration::from_millis(100);
    c.timeout = timeout;
    let mut b = Dynamixel::new(c).unwrap();
    b.configure(&chain.view()).unwrap();
    assert!(!read(&mut b, 2).unwrap().stale);

    emu.set_silent(2, true);
    // The silent servo is moved too: its reading must not follow.
    emu.set_position(1, 2048.0 + 100.0);
    emu.set_position(2, 2048.0 + 200.0);
    let t = Instant::now();
    let r = read(&mut b, 2).unwrap();
    let elapsed = t.elapsed();
    assert!(r.stale);
    // Never much longer than the timeout (10× for a loaded machine).
    assert!(elapsed < 10 * timeout, "{elapsed:?}");
    // The servo that answered is fresh, the silent one keeps its last value.
    assert!(close(r.position[0], 100.0 * TICK));
    assert_eq!(r.position[1], 0.0);

    emu.set_silent(2, false);
    let r = read(&mut b, 2).unwrap();
    assert!(!r.stale);
    assert!(close(r.position[1], 200.0 * TICK));
}

#[test]
fn activate_sets_position_mode_and_goals_respect_the_servo_limits() {
    let servos = vec![
        ServoConfig::xl430(1).operating_mode(1), // velocity mode
        ServoConfig::xl430(2).operating_mode(4), // extended position
        ServoConfig::xl430(3),
    ];
    let (emu, path) = Emulator::spawn_with(servos, TimeSource::Manual).unwrap();
    emu.write_table(3, table::MIN_POSITION_LIMIT, &1000u32.to_le_bytes());
    emu.write_table(3, table::MAX_POSITION_LIMIT, &3000u32.to_le_bytes());
    let chain = FakeChain::angular(&["a", "b", "c"]);
    let mut b = Dynamixel::new(config(path.to_str().unwrap(), &[1, 2, 3])).unwrap();
    b.configure(&chain.view()).unwrap();
    b.activate().unwrap();
    assert_eq!(
        emu.servo(1).unwrap().operating_mode,
        3,
        "switched to position"
    );
    assert_eq!(
        emu.servo(2).unwrap().operating_mode,
        4,
        "a position mode is kept"
    );
    assert_eq!(
        b.channel_goal_ranges(),
        vec![(0, 4095), (-1_048_575, 1_048_575), (1000, 3000)]
    );
    // 10 rad is far outside 0..4095 ticks around 2048: clamped, not dropped.
    write(&mut b, &emu, &[10.0, 10.0, -10.0]);
    assert_eq!(emu.goal_position(1), Some(4095));
    assert_eq!(emu.goal_position(2), Some(2048 + 6519));
    assert_eq!(emu.goal_position(3), Some(1000));

    let before = emu.stats().packets;
    let e = b
        .write(0.0, 0.001, &[0.0, f64::NAN, 0.0])
        .err()
        .unwrap()
        .message;
    assert!(e.contains("joint `b`") && e.contains("ID 2"), "{e}");
    // Nothing was sent: the next round trip is the only packet since.
    read(&mut b, 3).unwrap();
    assert_eq!(emu.stats().packets, before + 1);
    assert_eq!(emu.goal_position(1), Some(4095));
}

#[test]
fn dropping_an_active_backend_disables_torque() {
    let (emu, path) = emulator(&[1]);
    let chain = FakeChain::angular(&["a"]);
    let mut b = Dynamixel::new(config(&path, &[1])).unwrap();
    b.configure(&chain.view()).unwrap();
    b.activate().unwrap();
    assert_eq!(emu.torque_enabled(1), Some(true));
    drop(b);
    assert_eq!(emu.torque_enabled(1), Some(false));
}

/// Parameter values as the host passes them: declaration order, defaults applied.
#[test]
fn create_reads_the_declared_parameters() {
    let texts = [("port", "/dev/ttyUSB3"), ("joints", " b , a ")];
    let vectors: [(&str, Vec<f64>); 3] = [
        ("ids", vec![4.0, 5.0]),
        ("direction", vec![1.0, -1.0]),
        ("zero_offset", vec![0.0, 4096.0]),
    ];
    let values: Vec<ParamValue> = Dynamixel::PARAMS
        .iter()
        .map(|d| {
            // SAFETY: the declarations are the plugin's static strings.
            let name = unsafe { d.name.as_str() }.unwrap();
            let mut v = ParamValue {
                number: d.default_number,
                text: d.default_text,
                vector: d.default_vector,
                vector_len: d.default_vector_len,
            };
            if d.ty == PARAM_TEXT {
                if let Some((_, t)) = texts.iter().find(|(n, _)| *n == name) {
                    v.text = fulcrum_plugin_api::abi::AbiStr::borrow(t);
                }
            }
            if d.ty == PARAM_VECTOR {
                if let Some((_, x)) = vectors.iter().find(|(n, _)| *n == name) {
                    v.vector = x.as_ptr();
                    v.vector_len = x.len();
                }
            }
            v
        })
        .collect();
    // SAFETY: `values` points into `texts`, `vectors` and statics, all alive here.
    let params = unsafe { Params::new(Dynamixel::PARAMS, &values) };
    let b = Dynamixel::create(&params).unwrap();
    let c = b.config();
    assert_eq!(c.port, "/dev/ttyUSB3");
    assert_eq!(c.baud, 1_000_000);
    assert_eq!(c.timeout, Duration::from_millis(5));
    assert_eq!(c.ids, vec![4, 5]);
    assert_eq!(c.joints, vec!["b".to_string(), "a".to_string()]);
    assert_eq!(c.ticks_per_rev, 4096);
    assert!(c.gear_ratio.is_empty());
    assert_eq!(c.direction, vec![1.0, -1.0]);
    assert_eq!(Dynamixel::NAME, "dynamixel");
}

#[test]
fn config_validation() {
    let ok = Config::new("/dev/ttyUSB0", vec![1, 2]);
    assert!(ok.validate().is_ok());
    type Change = fn(&mut Config);
    let cases: [(Change, &str); 8] = [
        (|c| c.ids = vec![1, 1], "listed twice"),
        (|c| c.ids.clear(), "`ids` is empty"),
        (|c| c.direction = vec![1.0, 0.5], "must be 1 or -1"),
        (|c| c.gear_ratio = vec![1.0], "`gear_ratio` has 1 values"),
        (|c| c.gear_ratio = vec![1.0, -2.0], "must be positive"),
        (|c| c.joints = vec!["a".into()], "one joint per ID"),
        (|c| c.timeout = Duration::from_micros(200), "below 1 ms"),
        (|c| c.port = " ".into(), "`port` is empty"),
    ];
    for (change, expected) in cases {
        let mut c = ok.clone();
        change(&mut c);
        let e = c.validate().err().unwrap().message;
        assert!(e.contains(expected), "{e} (expected: {expected})");
    }
}

#[test]
fn the_exported_descriptor_names_the_plugin() {
    let d = &fulcrum_plugin_dynamixel::fulcrum_plugin_descriptor;
    // SAFETY: the descriptor's strings are the plugin's statics.
    assert_eq!(unsafe { d.name.as_str() }.unwrap(), "dynamixel");
    assert_eq!(d.kind, fulcrum_plugin_api::abi::KIND_BACKEND);
    assert_eq!(d.n_params, Dynamixel::PARAMS.len());
}
