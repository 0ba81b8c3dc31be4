//! The safety supervisor, each behaviour with the fault it injects, through a scripted
//! position-mode backend written here (an ideal drive: it goes where it is told, except
//! where the script says otherwise).

use std::sync::{Arc, Mutex};

use fulcrum_core::{BackendModel, BackendShape, CommandMode, ModelError, Motion, Space};
use fulcrum_runtime::{Gains, OperatingState, Segment, Servo, ServoConfig};

#[derive(Default)]
struct Script {
    /// Read cycles (1-based) that return no fresh data.
    silent: Vec<u64>,
    /// Read cycle that reports NaN for joint 0.
    nan_at: Option<u64>,
    /// (cycle, joint, offset): the encoder jumps by `offset` from that cycle on.
    jump: Option<(u64, usize, f64)>,
    /// A joint that does not follow its command.
    stuck: Option<usize>,
    /// Read cycle that reports a hardware error.
    error_at: Option<u64>,
    /// Read cycle from which every reading repeats the one before it (a frozen sensor or
    /// a driver replaying its last buffer).
    frozen_from: Option<u64>,
}

struct Mock {
    n: usize,
    pos: Vec<f64>,
    offset: Vec<f64>,
    cycle: u64,
    last: Vec<f64>,
    script: Arc<Mutex<Script>>,
    commands: Arc<Mutex<Vec<Vec<f64>>>>,
}

impl BackendModel for Mock {
    fn name(&self) -> &str {
        "mock"
    }
    fn shape(&self) -> BackendShape {
        BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Position,
            channels: self.n,
            hardware: false,
        }
    }
    fn activate(&mut self) -> Result<(), ModelError> {
        Ok(())
    }
    fn deactivate(&mut self) -> Result<(), ModelError> {
        Ok(())
    }
    fn read(
        &mut self,
        _t: f64,
        _dt: f64,
        position: &mut [f64],
        velocity: &mut [f64],
    ) -> Result<bool, ModelError> {
        self.cycle += 1;
        let s = self.script.lock().unwrap();
        if s.error_at == Some(self.cycle) {
            return Err(ModelError {
                call: "read",
                message: "overload (bit 5)".into(),
                panicked: false,
            });
        }
        if s.silent.contains(&self.cycle) {
            return Ok(false);
        }
        if let Some((c, j, off)) = s.jump {
            if self.cycle == c {
                self.offset[j] += off;
            }
        }
        let frozen = s.frozen_from.is_some_and(|c| self.cycle >= c);
        for j in 0..self.n {
            position[j] = if frozen {
                self.last[j]
            } else {
                self.pos[j] + self.offset[j]
            };
            velocity[j] = 0.0;
        }
        self.last = position.to_vec();
        if s.nan_at == Some(self.cycle) {
            position[0] = f64::NAN;
        }
        Ok(true)
    }
    fn write(&mut self, _t: f64, _dt: f64, command: &[f64]) -> Result<(), ModelError> {
        let stuck = self.script.lock().unwrap().stuck;
        for j in 0..self.n {
            if stuck != Some(j) {
                self.pos[j] = command[j];
            }
        }
        self.commands.lock().unwrap().push(command.to_vec());
        Ok(())
    }
}

const DT: f64 = 1e-3;

fn servo(script: Script) -> (Servo, Arc<Mutex<Vec<Vec<f64>>>>) {
    let n = 2;
    let commands = Arc::new(Mutex::new(Vec::new()));
    let backend = Mock {
        n,
        pos: vec![0.1, 0.2],
        offset: vec![0.0; n],
        cycle: 0,
        last: vec![0.0; n],
        script: Arc::new(Mutex::new(script)),
        commands: commands.clone(),
    };
    let config = ServoConfig {
        dt: DT,
        names: vec!["a".into(), "b".into()],
        motions: vec![Motion::Angular, Motion::Linear],
        gains: vec![
            Gains {
                kp: 0.0,
                ki: 0.0,
                kd: 0.0,
                kff: 0.0
            };
            n
        ],
        effort_limit: vec![1.0; n],
        lower: vec![-1.0, -0.5],
        upper: vec![1.0, 0.5],
        tracking_tolerance: vec![0.01, 0.01],
        max_jump: vec![0.05, 0.05],
        silent_hold_cycles: 3,
        silent_timeout: 0.02,
        frozen_timeout: 0.05,
    };
    let mut s = Servo::new(Box::new(backend), config).unwrap();
    s.activate(0.0).unwrap();
    (s, commands)
}

/// A segment moving both joints at `rate` from `s0` starting at `t0`.
fn moving(s0: [f64; 2], rate: f64, t0: f64) -> Segment {
    let mut seg = Segment::hold(&s0, t0, 0.01);
    seg.sdot[0] = rate;
    seg.sdot[1] = rate;
    seg.seq = 1;
    seg
}

#[test]
fn a_short_silence_holds_the_last_setpoint_and_a_long_one_faults_naming_backend_and_count() {
    // Read cycles (activation is cycle 1, servo step k is cycle k + 2) 3..=7 silent: five
    // cycles, beyond the 3 that hold, under the 20 ms time-out.
    let (mut s, cmds) = servo(Script {
        silent: (3..=7).collect(),
        ..Script::default()
    });
    let seg = Segment::hold(&[0.1, 0.2], 0.0, 0.01);
    for k in 0..10u64 {
        let sample = s.step(k as f64 * DT, &seg);
        let cycle = k + 2;
        if (3..=7).contains(&cycle) {
            assert!(!sample.fresh);
            // Held from the third silent cycle on.
            assert_eq!(sample.held, cycle >= 5, "cycle {cycle}");
        }
    }
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(s.stale_cycles, 5);
    // While silent, the last command was re-sent unchanged.
    let c = cmds.lock().unwrap();
    assert!(c[1..6].iter().all(|x| *x == c[0]), "{:?}", &c[..7]);
    drop(c);

    // 25 silent cycles from the reading at activation (t = 0): FAULT when 20 ms of the
    // run's clock have passed without fresh data, at t = 20 ms (time, not a cycle count).
    let (mut s, _) = servo(Script {
        silent: (2..=26).collect(),
        ..Script::default()
    });
    for k in 0..30 {
        s.step(k as f64 * DT, &seg);
    }
    assert_eq!(s.state(), OperatingState::Fault);
    let f = s.fault().unwrap();
    assert!((f.t - 0.020).abs() < 1e-12, "FAULT at t = {}", f.t);
    assert!(
        f.message
            .contains("backend `mock` silent for 20.0 ms (21 cycles without fresh data), over its 20.0 ms time-out"),
        "{}",
        f.message
    );

    // Cycles longer than their period (a read that blocks): the silence is the time that
    // passed, so the FAULT comes after 20 ms of the clock, at the 5th slow cycle, not the 20th.
    let (mut s, _) = servo(Script {
        silent: (2..=26).collect(),
        ..Script::default()
    });
    for k in 0..30 {
        s.step(k as f64 * 5.0 * DT, &seg);
        if s.state() == OperatingState::Fault {
            break;
        }
    }
    let f = s.fault().expect("a FAULT");
    assert!((f.t - 0.020).abs() < 1e-12, "FAULT at t = {}", f.t);
    assert!(
        f.message.contains("silent for 20.0 ms (5 cycles"),
        "{}",
        f.message
    );
}

#[test]
fn a_tracking_error_beyond_tolerance_faults_naming_the_joint_and_both_values() {
    let (mut s, _) = servo(Script {
        stuck: Some(1),
        ..Script::default()
    });
    let seg = moving([0.1, 0.2], 1.0, 0.0);
    let mut k = 0;
    while s.state() == OperatingState::Enabled && k < 100 {
        s.step(k as f64 * DT, &seg);
        k += 1;
    }
    assert_eq!(s.state(), OperatingState::Fault);
    let m = &s.fault().unwrap().message;
    assert!(
        m.contains("joint `b`: tracking error: setpoint 0.21"),
        "{m}"
    );
    assert!(
        m.contains("measured 0.2 m") && m.contains("tolerance 1e-2"),
        "{m}"
    );
    // Joint a followed, so it is not the one named.
    assert!(!m.contains("joint `a`"), "{m}");
}

#[test]
fn an_encoder_jump_faults() {
    let (mut s, _) = servo(Script {
        jump: Some((5, 0, 0.3)),
        ..Script::default()
    });
    let seg = Segment::hold(&[0.1, 0.2], 0.0, 0.01);
    for k in 0..10 {
        s.step(k as f64 * DT, &seg);
    }
    assert_eq!(s.state(), OperatingState::Fault);
    let m = &s.fault().unwrap().message;
    assert!(
        m.contains("joint `a`: encoder jumped from 0.1 rad (5.729577951 deg) to 0.4 rad"),
        "{m}"
    );
}

#[test]
fn a_hardware_error_faults_naming_the_backend() {
    let (mut s, _) = servo(Script {
        error_at: Some(4),
        ..Script::default()
    });
    let seg = Segment::hold(&[0.1, 0.2], 0.0, 0.01);
    for k in 0..6 {
        s.step(k as f64 * DT, &seg);
    }
    let m = &s.fault().unwrap().message;
    assert!(
        m.contains("backend `mock`: hardware fault") && m.contains("overload"),
        "{m}"
    );
}

#[test]
fn nan_in_a_measurement_or_a_command_refuses_the_cycle_and_holds() {
    let (mut s, cmds) = servo(Script {
        nan_at: Some(5),
        ..Script::default()
    });
    let seg = moving([0.1, 0.2], 0.5, 0.0);
    for k in 0..8 {
        s.step(k as f64 * DT, &seg);
    }
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(s.refused_cycles, 1);
    let c = cmds.lock().unwrap();
    // Read cycle 5 is servo step 3: it re-sent step 2's command.
    assert_eq!(c[3], c[2]);
    assert_ne!(c[4], c[3]);
    assert!(c.iter().all(|x| x.iter().all(|v| v.is_finite())));
    drop(c);

    // A segment with a NaN (a command that would be NaN).
    let (mut s, cmds) = servo(Script::default());
    let mut bad = moving([0.1, 0.2], 0.5, 0.0);
    bad.sdot[1] = f64::NAN;
    s.step(0.0, &Segment::hold(&[0.1, 0.2], 0.0, 0.01));
    s.step(DT, &bad);
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(s.refused_cycles, 1);
    let c = cmds.lock().unwrap();
    assert_eq!(c[1], c[0]);
}

#[test]
fn commanded_positions_never_leave_the_joint_limits() {
    let (mut s, cmds) = servo(Script::default());
    // Asks joint a towards +∞ at 5 rad/s and joint b at 5 m/s (within the tracking
    // tolerance per cycle), for far longer than the limits allow.
    let mut seg = moving([0.1, 0.2], 5.0, 0.0);
    seg.duration = 10.0;
    for k in 0..400 {
        s.step(k as f64 * DT, &seg);
        if s.state() != OperatingState::Enabled {
            break;
        }
    }
    let c = cmds.lock().unwrap();
    let max_a = c.iter().map(|x| x[0]).fold(f64::NEG_INFINITY, f64::max);
    let max_b = c.iter().map(|x| x[1]).fold(f64::NEG_INFINITY, f64::max);
    assert!(
        max_a <= 1.0 && max_b <= 0.5,
        "commands reached {max_a}, {max_b}"
    );
    assert!(
        max_a > 0.99 && max_b > 0.49,
        "never reached the limits: {max_a}, {max_b}"
    );
}

#[test]
fn after_a_fault_nothing_moves_until_reset_which_reseeds_from_the_measured_state() {
    let (mut s, cmds) = servo(Script {
        jump: Some((3, 0, 0.3)),
        ..Script::default()
    });
    let seg = moving([0.1, 0.2], 0.2, 0.0);
    for k in 0..20 {
        s.step(k as f64 * DT, &seg);
    }
    assert_eq!(s.state(), OperatingState::Fault);
    let c = cmds.lock().unwrap().clone();
    let first_fault = c.iter().position(|x| x[0] == c[c.len() - 1][0]).unwrap();
    // From the fault on, every command is the same hold position: zero commanded motion.
    assert!(
        c[first_fault..].iter().all(|x| *x == c[c.len() - 1]),
        "{:?}",
        &c[first_fault..]
    );
    // Reset: the setpoint starts from the measured state, so the first command after the
    // reset is where the robot is (no jump), whatever the optimizer's old plan said.
    let measured = s.measured().to_vec();
    s.reset();
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(s.setpoint(), &measured[..]);
    let here = Segment::hold(&measured, 20.0 * DT, 0.01);
    s.step(20.0 * DT, &here);
    let last = cmds.lock().unwrap().last().unwrap().clone();
    for j in 0..2 {
        assert!(
            (last[j] - measured[j]).abs() < 1e-15,
            "joint {j}: {} vs {}",
            last[j],
            measured[j]
        );
    }
}

/// Reliability row 3: frozen data (the same reading, bit for bit, while the setpoint moves)
/// is silence: past `frozen_timeout` (50 ms here) the servo faults, the message naming the
/// frozen data and the real time. At rest a repeating reading is normal: no fault.
#[test]
fn frozen_data_while_moving_is_silence_and_faults_at_its_time_out_but_not_at_rest() {
    // Frozen from read cycle 10 (servo step 8, t = 8 ms), commanded to move at 0.15 /s:
    // half the 0.01 tracking tolerance after 33 ms, the 50 ms time-out at t = 58 ms, while
    // the tracking error (0.15 · 0.05 = 0.0075) is still under its tolerance.
    let (mut s, _) = servo(Script {
        frozen_from: Some(10),
        ..Script::default()
    });
    // A segment lasts one optimizer tick: a fresh one each step keeps the setpoint moving.
    let at = |t: f64, rate: f64| moving([0.1 + rate * t, 0.2 + rate * t], rate, t);
    let mut fault_t = None;
    for k in 0..200u64 {
        let t = k as f64 * DT;
        s.step(t, &at(t, 0.15));
        if s.state() == OperatingState::Fault {
            fault_t = Some(t);
            break;
        }
    }
    let t = fault_t.expect("frozen data never faulted");
    // The reading of step 8 is the first repeat; 50 ms later (step 58) it is silence.
    assert!((t - 0.058).abs() < 1.5e-3, "FAULT at t = {t}");
    let m = &s.fault().unwrap().message;
    assert!(
        m.contains("data frozen: the same reading on every channel for 50.0 ms while the setpoint moved by more than half its tracking tolerance, over its 50.0 ms time-out"),
        "{m}"
    );
    assert!(s.frozen_cycles >= 1);

    // At rest the same frozen backend is fine: nothing is commanded to move.
    let (mut s, _) = servo(Script {
        frozen_from: Some(10),
        ..Script::default()
    });
    let rest = Segment::hold(&[0.1, 0.2], 0.0, 0.01);
    for k in 0..300u64 {
        s.step(k as f64 * DT, &rest);
    }
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(s.frozen_cycles, 0);

    // A slow motion (a coarse encoder repeats while it passes less than half a tolerance):
    // 0.01 /s for 300 ms is 0.003, under 0.005: no fault however long the reading repeats.
    let (mut s, _) = servo(Script {
        frozen_from: Some(10),
        ..Script::default()
    });
    for k in 0..300u64 {
        let t = k as f64 * DT;
        s.step(t, &at(t, 0.01));
    }
    assert_eq!(s.state(), OperatingState::Enabled, "{:?}", s.fault());
    assert_eq!(s.frozen_cycles, 0);
}
