//! The software PID of an effort-mode backend (docs/runtime.md, "Loops": `u = kp e + ki ∫e +
//! kd (v_ref − v) + kff v_ref`, saturated at `effort_limit`, conditional integration as
//! anti-windup), through the servo's public API over a scripted amplifier written here: the
//! test sets what the encoders read each cycle and records every effort written. Each
//! claim is checked against an independent evaluation of the formula, cycle by cycle.

use std::sync::{Arc, Mutex};

use fulcrum_core::{BackendModel, BackendShape, CommandMode, ModelError, Motion, Space};
use fulcrum_runtime::{Gains, OperatingState, Segment, Servo, ServoConfig};

const DT: f64 = 1e-3;

/// What the encoders read next (position, velocity), and the efforts written.
#[derive(Default)]
struct Bench {
    reading: (f64, f64),
    efforts: Vec<f64>,
}

/// One joint behind a plain amplifier: reads what the bench says, records the effort.
struct Amplifier(Arc<Mutex<Bench>>);

impl BackendModel for Amplifier {
    fn name(&self) -> &str {
        "amplifier"
    }
    fn shape(&self) -> BackendShape {
        BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Effort,
            channels: 1,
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
        let (p, v) = self.0.lock().unwrap().reading;
        position[0] = p;
        velocity[0] = v;
        Ok(true)
    }
    fn write(&mut self, _t: f64, _dt: f64, command: &[f64]) -> Result<(), ModelError> {
        self.0.lock().unwrap().efforts.push(command[0]);
        Ok(())
    }
}

/// A servo over the amplifier with `gains` and `limit`, activated with the encoder at
/// `start`; generous supervisor bounds (tracking 1 rad, jump 1 rad) unless `tracking` says.
fn servo(gains: Gains, limit: f64, start: f64, tracking: f64) -> (Servo, Arc<Mutex<Bench>>) {
    let bench = Arc::new(Mutex::new(Bench {
        reading: (start, 0.0),
        efforts: Vec::new(),
    }));
    let config = ServoConfig {
        dt: DT,
        names: vec!["theta".into()],
        motions: vec![Motion::Angular],
        gains: vec![gains],
        effort_limit: vec![limit],
        lower: vec![-10.0],
        upper: vec![10.0],
        tracking_tolerance: vec![tracking],
        max_jump: vec![1.0],
        silent_hold_cycles: 3,
        silent_timeout: 0.02,
        frozen_timeout: 0.05,
    };
    let mut s = Servo::new(Box::new(Amplifier(bench.clone())), config).unwrap();
    assert_eq!(s.mode(0), CommandMode::Effort);
    s.activate(0.0).unwrap();
    (s, bench)
}

/// A segment from `s0` at `rate` (rad/s) starting at t = 0, lasting `duration` s.
fn ramp(s0: f64, rate: f64, duration: f64) -> Segment {
    let mut seg = Segment::hold(&[s0], 0.0, duration);
    seg.sdot[0] = rate;
    seg.seq = 1;
    seg
}

/// The formula, evaluated here: its state (the integral) and one cycle.
struct Reference {
    g: Gains,
    limit: f64,
    integ: f64,
}

impl Reference {
    fn cycle(&mut self, setpoint: f64, vref: f64, pos: f64, vel: f64) -> f64 {
        let g = self.g;
        let e = setpoint - pos;
        let unsat = g.kp * e + g.ki * self.integ + g.kd * (vref - vel) + g.kff * vref;
        // Integrate unless saturated in the direction the error pushes.
        if !((unsat > self.limit && e > 0.0) || (unsat < -self.limit && e < 0.0)) {
            self.integ += e * DT;
        }
        let u = g.kp * e + g.ki * self.integ + g.kd * (vref - vel) + g.kff * vref;
        u.clamp(-self.limit, self.limit)
    }
}

/// Encoder readings that wander around the ramp (so that every term is non-zero).
fn reading(k: u64, s0: f64, rate: f64) -> (f64, f64) {
    let t = k as f64 * DT;
    let x = k as f64;
    (
        s0 + rate * t - 2e-3 * (0.37 * x).sin(),
        rate + 0.05 * (0.23 * x).cos(),
    )
}

#[test]
fn each_term_of_the_effort_pid_is_its_gain_times_its_signal() {
    let (s0, rate) = (0.1, 0.5);
    let one = |kp, ki, kd, kff| Gains { kp, ki, kd, kff };
    // Each term alone, then all four: a gain applied to the wrong signal, a sign, a
    // missing term or an integral of the wrong thing fails one of them.
    for g in [
        one(470.0, 0.0, 0.0, 0.0),
        one(0.0, 9400.0, 0.0, 0.0),
        one(0.0, 0.0, 2.35, 0.0),
        one(0.0, 0.0, 0.0, 2.35),
        one(470.0, 9400.0, 2.35, 2.35),
    ] {
        let (mut s, bench) = servo(g, 1e6, s0, 1.0);
        let seg = ramp(s0, rate, 10.0);
        let mut r = Reference {
            g,
            limit: 1e6,
            integ: 0.0,
        };
        let mut largest = 0.0f64;
        for k in 0..500u64 {
            let t = k as f64 * DT;
            let (p, v) = reading(k, s0, rate);
            bench.lock().unwrap().reading = (p, v);
            let sample = s.step(t, &seg);
            assert_eq!(sample.state, OperatingState::Enabled, "{g:?} cycle {k}");
            let (sp, vref) = seg.at(0, t);
            let want = r.cycle(sp, vref, p, v);
            let got = *bench.lock().unwrap().efforts.last().unwrap();
            assert!(
                (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "{g:?} cycle {k}: effort {got}, the formula gives {want}"
            );
            assert_eq!(s.command()[0], got);
            largest = largest.max(want.abs());
        }
        assert!(largest > 1e-2, "{g:?}: the term never acted ({largest})");
    }
}

#[test]
fn feed_forward_alone_commands_kff_times_the_reference_rate() {
    // The encoder exactly on the ramp (no error, the velocity the reference's): only the
    // feed-forward acts, u = kff · v_ref, whatever kp, ki and kd are.
    let g = Gains {
        kp: 470.0,
        ki: 9400.0,
        kd: 2.35,
        kff: 2.35,
    };
    let (s0, rate) = (0.2, -0.75);
    let (mut s, bench) = servo(g, 12.0, s0, 1.0);
    let seg = ramp(s0, rate, 0.2);
    for k in 0..200u64 {
        let t = k as f64 * DT;
        let (sp, vref) = seg.at(0, t);
        bench.lock().unwrap().reading = (sp, vref);
        s.step(t, &seg);
        let u = *bench.lock().unwrap().efforts.last().unwrap();
        assert_eq!(u, g.kff * rate, "cycle {k}");
    }
    // The ramp's end: the reference stops, and so does the feed-forward.
    let t = 0.25;
    let (sp, vref) = seg.at(0, t);
    assert_eq!(vref, 0.0);
    bench.lock().unwrap().reading = (sp, 0.0);
    s.step(t, &seg);
    assert_eq!(s.state(), OperatingState::Enabled);
    assert_eq!(*bench.lock().unwrap().efforts.last().unwrap(), 0.0);
}

#[test]
fn the_effort_saturates_at_its_limit_in_both_directions() {
    let g = Gains {
        kp: 470.0,
        ki: 0.0,
        kd: 0.0,
        kff: 0.0,
    };
    for (target, limit) in [(0.5, 12.0), (-0.5, 12.0), (0.5, 3.0)] {
        let (mut s, bench) = servo(g, limit, 0.0, 1.0);
        let seg = Segment::hold(&[target], 0.0, 10.0);
        for k in 0..20u64 {
            s.step(k as f64 * DT, &seg);
        }
        let efforts = bench.lock().unwrap().efforts.clone();
        // 470 V/rad × 0.5 rad = 235 V unsaturated.
        let want = limit * f64::signum(target);
        assert!(
            efforts.iter().all(|&u| u == want),
            "target {target}, limit {limit}: {efforts:?}"
        );
    }
}

#[test]
fn the_integrator_does_not_wind_up_while_saturated_and_resumes_at_once() {
    // The joint is stuck at 0 while the setpoint is 0.5 rad: the PI output saturates at
    // once (kp e = 5 V over the 1 V limit) and the integrator must stop. After 200 stuck
    // cycles the joint frees itself and reads 0.49 rad: the effort is the small
    // unsaturated kp e + ki ∫e at once. A wound-up integrator (200 × 0.5 rad × 1 ms = 0.1
    // rad·s, × ki = 10 V) would hold the output at its limit and overshoot.
    let g = Gains {
        kp: 10.0,
        ki: 100.0,
        kd: 0.0,
        kff: 0.0,
    };
    let (mut s, bench) = servo(g, 1.0, 0.0, 1.0);
    let seg = Segment::hold(&[0.5], 0.0, 10.0);
    for k in 0..200u64 {
        s.step(k as f64 * DT, &seg);
    }
    assert!(
        bench.lock().unwrap().efforts.iter().all(|&u| u == 1.0),
        "not saturated while stuck"
    );
    bench.lock().unwrap().reading = (0.49, 0.0);
    s.step(200.0 * DT, &seg);
    let u = *bench.lock().unwrap().efforts.last().unwrap();
    // e = 0.01: kp e = 0.1, and the integral holds only this cycle's e·dt (1e-5 rad·s).
    let want = 10.0 * 0.01 + 100.0 * (0.01 * DT);
    assert!(
        (u - want).abs() < 1e-12,
        "effort {u} V after the stall, want {want} V"
    );
}

#[test]
fn the_integrator_runs_when_the_error_pushes_against_the_saturation() {
    // Saturated by the feed-forward (kff · v_ref = 5 V over a 1 V limit) while the joint
    // is ahead of its setpoint (e < 0): the error pushes the output back out of saturation,
    // so the integrator must keep integrating (conditional integration stops it only when
    // the error pushes further into the limit).
    let g = Gains {
        kp: 0.0,
        ki: 100.0,
        kd: 0.0,
        kff: 10.0,
    };
    let (s0, rate) = (0.0, 0.5);
    let (mut s, bench) = servo(g, 1.0, s0, 1.0);
    let seg = ramp(s0, rate, 0.1);
    let mut r = Reference {
        g,
        limit: 1.0,
        integ: 0.0,
    };
    for k in 0..100u64 {
        let t = k as f64 * DT;
        let (sp, vref) = seg.at(0, t);
        // 0.1 rad ahead, at the reference's speed.
        bench.lock().unwrap().reading = (sp + 0.1, vref);
        s.step(t, &seg);
        r.cycle(sp, vref, sp + 0.1, vref);
    }
    assert!(
        (r.integ + 100.0 * 0.1 * DT).abs() < 1e-12,
        "the reference integrated {}",
        r.integ
    );
    // The reference stops (past the ramp's end): no feed-forward, and the integral of the
    // 100 cycles shows alone: ki ∫e = 100 × (−0.01 − 1e-4) = −1.01 V → the lower limit.
    // Had the integrator stopped while saturated, ∫e would be −1e-4 and the effort −0.01 V.
    let t = 0.15;
    let (sp, vref) = seg.at(0, t);
    assert_eq!(vref, 0.0);
    bench.lock().unwrap().reading = (sp + 0.1, 0.0);
    s.step(t, &seg);
    assert_eq!(s.state(), OperatingState::Enabled);
    let u = *bench.lock().unwrap().efforts.last().unwrap();
    assert_eq!(
        u, -1.0,
        "the integrator did not run while saturated by the feed-forward"
    );
}

#[test]
fn a_fault_commands_zero_effort_and_a_reset_clears_the_integrator() {
    let g = Gains {
        kp: 10.0,
        ki: 100.0,
        kd: 0.0,
        kff: 0.0,
    };
    // Tracking tolerance 0.05 rad: a joint stuck 0.04 rad short integrates, then the
    // setpoint moves past the tolerance and the supervisor faults.
    let (mut s, bench) = servo(g, 12.0, 0.0, 0.05);
    let near = Segment::hold(&[0.04], 0.0, 10.0);
    for k in 0..100u64 {
        s.step(k as f64 * DT, &near);
    }
    assert_eq!(s.state(), OperatingState::Enabled);
    assert!(*bench.lock().unwrap().efforts.last().unwrap() > 0.4);
    let far = Segment::hold(&[0.2], 0.1, 10.0);
    s.step(0.1, &far);
    assert_eq!(s.state(), OperatingState::Fault);
    // Zero effort from the faulting cycle on, whatever the error.
    for k in 101..110u64 {
        s.step(k as f64 * DT, &far);
    }
    let efforts = bench.lock().unwrap().efforts.clone();
    assert!(
        efforts[100..].iter().all(|&u| u == 0.0),
        "{:?}",
        &efforts[100..]
    );
    // Reset: the setpoint re-seeded from the measured 0 and the integral cleared, so the
    // first cycle back towards 0.04 rad is kp e + ki e dt, not the 100 cycles' integral.
    s.reset();
    assert_eq!(s.state(), OperatingState::Enabled);
    s.step(0.11, &near);
    let u = *bench.lock().unwrap().efforts.last().unwrap();
    let want = 10.0 * 0.04 + 100.0 * (0.04 * DT);
    assert!((u - want).abs() < 1e-12, "after reset: {u}, want {want}");
}
