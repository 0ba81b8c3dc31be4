//! The servo loop: reads the backend, runs the safety supervisor, interpolates the
//! optimizer's latest setpoint segment, and writes either position setpoints (smart drives)
//! or the output of a per-joint software PID with anti-windup and feed-forward (plain
//! amplifiers, as the paper's LoPoMoCo set-up). Allocation-free after construction.
//!
//! Operating states follow CRTK: `Disabled` (before activation), `Enabled`, `Fault`. In
//! `Fault` the servo commands zero motion (zero effort, or the positions measured when the
//! fault happened) until [`Servo::reset`], which re-seeds the setpoint from the measured
//! state so that nothing jumps.

use fulcrum_core::{BackendModel, CommandMode, Motion};

/// Most joints the fixed-size loop buffers hold.
pub const MAX_DOF: usize = 32;

/// Most attempts to deactivate the backend at the stop.
pub const DEACTIVATE_ATTEMPTS: u32 = 3;
/// No new attempt to deactivate starts after this long.
pub const DEACTIVATE_WITHIN: std::time::Duration = std::time::Duration::from_millis(1500);
/// The pause between two attempts to deactivate.
pub const DEACTIVATE_PAUSE: std::time::Duration = std::time::Duration::from_millis(50);

/// CRTK operating state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperatingState {
    /// Not activated.
    Disabled,
    /// Running.
    Enabled,
    /// Stopped by the supervisor: zero commanded motion until reset.
    Fault,
}

impl OperatingState {
    /// CRTK name.
    pub fn name(self) -> &'static str {
        match self {
            OperatingState::Disabled => "DISABLED",
            OperatingState::Enabled => "ENABLED",
            OperatingState::Fault => "FAULT",
        }
    }
}

/// A setpoint segment published by the optimizer: `s(t) = s0 + ṡ (t − t0)` for
/// `t ∈ [t0, t0 + duration]`, held at its end afterwards. `Copy`, fixed size, so it can be
/// handed over as a latest value without allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start time, s.
    pub t0: f64,
    /// Length, s (the optimizer period).
    pub duration: f64,
    /// Setpoint at t0 (SI), first `dof` entries.
    pub s0: [f64; MAX_DOF],
    /// Rate over the segment (SI).
    pub sdot: [f64; MAX_DOF],
    /// Sequence number (0: none published yet).
    pub seq: u64,
}

impl Segment {
    /// A segment holding `s` still.
    pub fn hold(s: &[f64], t0: f64, duration: f64) -> Self {
        let mut s0 = [0.0; MAX_DOF];
        s0[..s.len()].copy_from_slice(s);
        Segment {
            t0,
            duration,
            s0,
            sdot: [0.0; MAX_DOF],
            seq: 0,
        }
    }
    /// Setpoint and rate at `t`.
    pub fn at(&self, j: usize, t: f64) -> (f64, f64) {
        let tau = t - self.t0;
        if tau <= 0.0 {
            (self.s0[j], self.sdot[j])
        } else if tau >= self.duration {
            (self.s0[j] + self.sdot[j] * self.duration, 0.0)
        } else {
            (self.s0[j] + self.sdot[j] * tau, self.sdot[j])
        }
    }
}

/// PID gains of one joint, SI (effort per rad or per m): `u = kp e + ki ∫e + kd ė + kff v_ref`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Proportional.
    pub kp: f64,
    /// Integral.
    pub ki: f64,
    /// Derivative (on ė = v_ref − v_measured).
    pub kd: f64,
    /// Velocity feed-forward.
    pub kff: f64,
}

/// Everything the servo and its supervisor need, per joint where it varies.
#[derive(Clone, Debug)]
pub struct ServoConfig {
    /// Servo period, s.
    pub dt: f64,
    /// Joint names (for messages).
    pub names: Vec<String>,
    /// Joint types (for messages and units).
    pub motions: Vec<Motion>,
    /// PID gains (effort backends).
    pub gains: Vec<Gains>,
    /// Effort saturation (e.g. the amplifier's voltage), per joint.
    pub effort_limit: Vec<f64>,
    /// Joint position limits: setpoints are clamped to them.
    pub lower: Vec<f64>,
    /// Upper limits.
    pub upper: Vec<f64>,
    /// Largest allowed |setpoint − measured| before FAULT.
    pub tracking_tolerance: Vec<f64>,
    /// Largest allowed change of a measured position in one cycle before FAULT.
    pub max_jump: Vec<f64>,
    /// Silent cycles after which the setpoint is held.
    pub silent_hold_cycles: u32,
    /// Silent time after which the backend is declared faulty, s.
    pub silent_timeout: f64,
    /// How long the same reading may repeat, bit for bit on every channel, while the
    /// setpoint moves, before it counts as silence (frozen data), s.
    pub frozen_timeout: f64,
}

/// What the supervisor reports (allocates only when a fault is raised).
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// When, s.
    pub t: f64,
    /// What, naming the joint or backend and the values.
    pub message: String,
}

/// One servo cycle's summary, for telemetry (fixed size).
#[derive(Clone, Copy, Debug)]
pub struct ServoSample {
    /// Operating state after the cycle.
    pub state: OperatingState,
    /// Whether the backend gave fresh data.
    pub fresh: bool,
    /// Whether the setpoint is held (silent backend or refused cycle).
    pub held: bool,
}

/// The servo of one backend.
pub struct Servo {
    backend: Box<dyn BackendModel>,
    config: ServoConfig,
    /// Per channel: a group of backends may mix position drives and amplifiers.
    modes: [CommandMode; MAX_DOF],
    n: usize,
    pos: [f64; MAX_DOF],
    vel: [f64; MAX_DOF],
    prev_pos: [f64; MAX_DOF],
    prev_vel: [f64; MAX_DOF],
    have_prev: bool,
    integ: [f64; MAX_DOF],
    cmd: [f64; MAX_DOF],
    last_cmd: [f64; MAX_DOF],
    hold_pos: [f64; MAX_DOF],
    setpoint: [f64; MAX_DOF],
    silent: u32,
    /// Start (run time) of the first cycle of the current silence, NaN while the backend
    /// answers. Silence is measured from it in seconds of the run's clock (wall time in
    /// real time), not in cycles, and not from the last fresh reading: a servo thread the
    /// machine did not schedule for 30 ms gave the backend no chance to answer in that
    /// time, and its own stall is not the backend's silence.
    silent_since: f64,
    /// Run time of the last fresh reading (a silence is not older than it).
    last_fresh_t: f64,
    /// Since when the reading has been the same, bit for bit, and the setpoint then.
    frozen_since: Option<f64>,
    frozen_setpoint: [f64; MAX_DOF],
    /// Cycles whose data counted as silence because it was frozen.
    pub frozen_cycles: u64,
    state: OperatingState,
    fault: Option<Fault>,
    /// Cycles without fresh data.
    pub stale_cycles: u64,
    /// Cycles refused for non-finite data.
    pub refused_cycles: u64,
    /// Largest |setpoint − measured| seen, per joint.
    pub max_tracking_error: [f64; MAX_DOF],
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Servo {
    /// A servo for `backend` (its channels must be the chain's joints).
    pub fn new(backend: Box<dyn BackendModel>, config: ServoConfig) -> Result<Self, String> {
        let shape = backend.shape();
        let n = config.names.len();
        if n > MAX_DOF {
            return Err(format!("{n} joints, the servo holds at most {MAX_DOF}"));
        }
        if shape.channels != n {
            return Err(format!(
                "backend `{}` has {} channels, the chain has {n} joints",
                backend.name(),
                shape.channels
            ));
        }
        if shape.space != fulcrum_core::Space::Joint {
            return Err(format!(
                "backend `{}` works in actuator space; the servo needs joint-space channels \
                 (an inverse actuator map is not available yet)",
                backend.name()
            ));
        }
        let mut modes = [shape.command_mode; MAX_DOF];
        for (j, m) in modes.iter_mut().enumerate().take(n) {
            *m = backend.channel_mode(j);
        }
        Ok(Servo {
            modes,
            backend,
            config,
            n,
            pos: [0.0; MAX_DOF],
            vel: [0.0; MAX_DOF],
            prev_pos: [0.0; MAX_DOF],
            prev_vel: [0.0; MAX_DOF],
            have_prev: false,
            integ: [0.0; MAX_DOF],
            cmd: [0.0; MAX_DOF],
            last_cmd: [0.0; MAX_DOF],
            hold_pos: [0.0; MAX_DOF],
            setpoint: [0.0; MAX_DOF],
            silent: 0,
            silent_since: f64::NAN,
            last_fresh_t: 0.0,
            frozen_since: None,
            frozen_setpoint: [0.0; MAX_DOF],
            frozen_cycles: 0,
            state: OperatingState::Disabled,
            fault: None,
            stale_cycles: 0,
            refused_cycles: 0,
            max_tracking_error: [0.0; MAX_DOF],
        })
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &str {
        self.backend.name()
    }
    /// Whether the backend drives real hardware (its runs are real time only).
    pub fn drives_hardware(&self) -> bool {
        self.backend.shape().hardware
    }
    /// The command mode of joint `j`.
    pub fn mode(&self, j: usize) -> CommandMode {
        self.modes[j]
    }
    /// Operating state.
    pub fn state(&self) -> OperatingState {
        self.state
    }
    /// The fault that stopped the servo, if any.
    pub fn fault(&self) -> Option<&Fault> {
        self.fault.as_ref()
    }
    /// Last measured positions (measured_js).
    pub fn measured(&self) -> &[f64] {
        &self.pos[..self.n]
    }
    /// Last measured velocities.
    pub fn measured_velocity(&self) -> &[f64] {
        &self.vel[..self.n]
    }
    /// Current setpoint (setpoint_js).
    pub fn setpoint(&self) -> &[f64] {
        &self.setpoint[..self.n]
    }
    /// Last command written.
    pub fn command(&self) -> &[f64] {
        &self.last_cmd[..self.n]
    }

    /// Raises FAULT from outside (e.g. the optimizer failed); the first fault is kept.
    pub fn force_fault(&mut self, t: f64, message: String) {
        self.raise(t, message);
    }

    fn raise(&mut self, t: f64, message: String) {
        if self.state != OperatingState::Fault {
            self.state = OperatingState::Fault;
            self.hold_pos = self.pos;
            self.fault = Some(Fault { t, message });
        }
    }

    /// Activates the backend, reads the measured state and seeds the setpoint from it.
    pub fn activate(&mut self, t: f64) -> Result<(), Fault> {
        self.backend.activate().map_err(|e| Fault {
            t,
            message: format!("backend `{}`: activate failed: {e}", self.backend.name()),
        })?;
        let n = self.n;
        let fresh = self
            .backend
            .read(t, self.config.dt, &mut self.pos[..n], &mut self.vel[..n])
            .map_err(|e| Fault {
                t,
                message: format!("backend `{}`: hardware fault: {e}", self.backend.name()),
            })?;
        if !fresh || !finite(&self.pos[..n]) {
            return Err(Fault {
                t,
                message: format!(
                    "backend `{}` gave no valid first reading",
                    self.backend.name()
                ),
            });
        }
        self.prev_pos = self.pos;
        self.have_prev = true;
        self.silent_since = f64::NAN;
        self.last_fresh_t = t;
        self.setpoint = self.pos;
        self.last_cmd = self.zero_motion_at(&self.pos);
        self.state = OperatingState::Enabled;
        Ok(())
    }

    /// The first step of a controlled stop (signal, I/O error, end of run): commands zero
    /// motion once (the measured positions to a position drive, zero effort to an
    /// amplifier). The caller deactivates next.
    pub fn stop(&mut self, t: f64) {
        if self.state == OperatingState::Disabled {
            return;
        }
        if self.state == OperatingState::Enabled {
            self.hold_pos = self.pos;
        }
        self.zero_motion();
        self.write(t);
    }

    /// Disables the drives (torque off), retrying a failed attempt within a bound: at
    /// most [`DEACTIVATE_ATTEMPTS`] attempts, none started after
    /// [`DEACTIVATE_WITHIN`] (a bus that is gone makes each attempt wait for its write
    /// time-outs, and the stop must end). Returns how many attempts it took, or every
    /// attempt's failure: then the drives may still hold torque, and the run says so.
    pub fn deactivate(&mut self) -> Result<u32, String> {
        let start = std::time::Instant::now();
        let mut failures = Vec::new();
        for attempt in 1..=DEACTIVATE_ATTEMPTS {
            match self.backend.deactivate() {
                Ok(()) => {
                    if self.state == OperatingState::Enabled {
                        self.state = OperatingState::Disabled;
                    }
                    return Ok(attempt);
                }
                Err(e) => failures.push(e.to_string()),
            }
            if start.elapsed() + DEACTIVATE_PAUSE >= DEACTIVATE_WITHIN {
                break;
            }
            // A moment for a glitching bus to recover before the next attempt.
            std::thread::sleep(DEACTIVATE_PAUSE);
        }
        // The same failure each time is said once.
        let said = if failures.windows(2).all(|w| w[0] == w[1]) {
            format!(
                "{} attempt{}: {}",
                failures.len(),
                if failures.len() == 1 { "" } else { "s" },
                failures[0]
            )
        } else {
            failures
                .iter()
                .enumerate()
                .map(|(k, f)| format!("attempt {}: {f}", k + 1))
                .collect::<Vec<_>>()
                .join("; ")
        };
        Err(format!(
            "backend `{}`: deactivate failed ({said}, in {:.2} s): the drives may still hold torque",
            self.backend.name(),
            start.elapsed().as_secs_f64()
        ))
    }

    /// Leaves FAULT: the setpoint is re-seeded from the measured state (no jump) and the
    /// integrators are cleared. The caller re-seeds the optimizer's plan the same way.
    pub fn reset(&mut self) {
        self.setpoint = self.pos;
        self.integ = [0.0; MAX_DOF];
        self.silent = 0;
        self.silent_since = f64::NAN;
        self.last_fresh_t = f64::NEG_INFINITY;
        self.fault = None;
        self.state = OperatingState::Enabled;
    }

    fn write(&mut self, t: f64) {
        let n = self.n;
        if let Err(e) = self.backend.write(t, self.config.dt, &self.cmd[..n]) {
            let msg = format!("backend `{}`: write failed: {e}", self.backend.name());
            self.raise(t, msg);
        } else {
            self.last_cmd = self.cmd;
        }
    }

    /// Raises FAULT, commands zero motion for this cycle, and reports it.
    fn fault_cycle(&mut self, t: f64, message: String, fresh: bool) -> ServoSample {
        self.raise(t, message);
        self.zero_motion();
        self.write(t);
        ServoSample {
            state: self.state,
            fresh,
            held: true,
        }
    }

    /// Refuses this cycle (non-finite data): the last command is held and the cycle counted.
    fn refuse_cycle(&mut self, t: f64, fresh: bool) -> ServoSample {
        self.refused_cycles += 1;
        self.cmd = self.last_cmd;
        self.write(t);
        ServoSample {
            state: self.state,
            fresh,
            held: true,
        }
    }

    fn zero_motion(&mut self) {
        self.cmd = self.zero_motion_at(&self.hold_pos);
    }

    /// The command of zero motion with the drives held at `pos`: those positions to a
    /// position drive, zero effort to an amplifier.
    fn zero_motion_at(&self, pos: &[f64; MAX_DOF]) -> [f64; MAX_DOF] {
        let mut cmd = [0.0; MAX_DOF];
        for j in 0..self.n {
            if self.modes[j] == CommandMode::Position {
                cmd[j] = pos[j];
            }
        }
        cmd
    }

    /// The software PID of joint `j` towards its setpoint at reference rate `vref`.
    fn pid(&mut self, j: usize, vref: f64, dt: f64) -> f64 {
        let g = self.config.gains[j];
        let e = self.setpoint[j] - self.pos[j];
        let ed = vref - self.vel[j];
        let lim = self.config.effort_limit[j];
        let unsat = g.kp * e + g.ki * self.integ[j] + g.kd * ed + g.kff * vref;
        // Anti-windup by conditional integration: the integrator stops while the output
        // is saturated in the direction the error pushes.
        let saturated = (unsat > lim && e > 0.0) || (unsat < -lim && e < 0.0);
        if !saturated {
            self.integ[j] += e * dt;
        }
        let u = g.kp * e + g.ki * self.integ[j] + g.kd * ed + g.kff * vref;
        u.clamp(-lim, lim)
    }

    /// One servo cycle at time `t` following `segment`.
    pub fn step(&mut self, t: f64, segment: &Segment) -> ServoSample {
        let n = self.n;
        let dt = self.config.dt;
        if self.state == OperatingState::Disabled {
            return ServoSample {
                state: self.state,
                fresh: false,
                held: true,
            };
        }
        let fresh = self.read_backend(t, dt);
        let (fresh, frozen_for) = self.check_frozen(t, segment, fresh);
        self.prev_vel = self.vel;
        if self.state == OperatingState::Fault {
            self.zero_motion();
            self.write(t);
            return ServoSample {
                state: self.state,
                fresh,
                held: true,
            };
        }
        if !fresh {
            return self.hold_silent(t, dt, frozen_for, fresh);
        }
        let resumed_after_hold = self.silent >= self.config.silent_hold_cycles;
        self.silent = 0;
        self.silent_since = f64::NAN;
        self.last_fresh_t = t;
        if !finite(&self.pos[..n]) || !finite(&self.vel[..n]) {
            // Refuse the cycle: nothing is computed from it; the last command is held.
            self.pos = self.prev_pos;
            return self.refuse_cycle(t, fresh);
        }
        if let Some(msg) = self.encoder_jump() {
            return self.fault_cycle(t, msg, fresh);
        }
        self.prev_pos = self.pos;
        self.have_prev = true;
        let mut vref = [0.0; MAX_DOF];
        if !self.take_setpoint(t, segment, resumed_after_hold, &mut vref) {
            return self.refuse_cycle(t, fresh);
        }
        if let Some(msg) = self.tracking_fault() {
            return self.fault_cycle(t, msg, fresh);
        }
        for j in 0..n {
            self.cmd[j] = match self.modes[j] {
                CommandMode::Position => self.setpoint[j],
                CommandMode::Effort => self.pid(j, vref[j], dt),
            };
        }
        if !finite(&self.cmd[..n]) {
            self.refused_cycles += 1;
            self.cmd = self.last_cmd;
        }
        self.write(t);
        ServoSample {
            state: self.state,
            fresh,
            held: false,
        }
    }

    /// Reads the backend into `pos` and `vel`; whether the reading is fresh (a read that
    /// failed raises the FAULT and is not).
    #[inline]
    fn read_backend(&mut self, t: f64, dt: f64) -> bool {
        let n = self.n;
        let read = self
            .backend
            .read(t, dt, &mut self.pos[..n], &mut self.vel[..n]);
        match read {
            Err(e) => {
                let msg = format!("backend `{}`: hardware fault: {e}", self.backend.name());
                self.raise(t, msg);
                false
            }
            Ok(f) => f,
        }
    }

    /// Frozen data (reliability row 3): the same reading on every channel, bit for bit,
    /// for `frozen_timeout`, while the setpoint moved by more than half a tracking
    /// tolerance on some joint, is silence. At rest a reading legitimately repeats, and so
    /// does a working encoder during a slow motion (until the motion passes one count); but
    /// any encoder fine enough to servo with changes within half the tracking tolerance.
    /// (A segment that moves is needed to start counting.) Returns the reading's freshness
    /// and, when frozen data made it stale, for how long it has been frozen.
    #[inline]
    fn check_frozen(&mut self, t: f64, segment: &Segment, fresh: bool) -> (bool, Option<f64>) {
        let n = self.n;
        let moving = segment.sdot[..n].iter().any(|v| *v != 0.0);
        let same = self.have_prev
            && self.pos[..n]
                .iter()
                .zip(&self.prev_pos[..n])
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.vel[..n]
                .iter()
                .zip(&self.prev_vel[..n])
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if fresh && same && (moving || self.frozen_since.is_some()) {
            if self.frozen_since.is_none() {
                self.frozen_since = Some(t);
                self.frozen_setpoint = self.setpoint;
            }
            let since = self.frozen_since.unwrap_or(t);
            let moved = (0..n).any(|j| {
                (self.setpoint[j] - self.frozen_setpoint[j]).abs()
                    > 0.5 * self.config.tracking_tolerance[j]
            });
            if moved && t - since >= self.config.frozen_timeout - 1e-9 {
                self.frozen_cycles += 1;
                return (false, Some(t - since));
            }
        } else if fresh {
            self.frozen_since = None;
        }
        (fresh, None)
    }

    /// A cycle without fresh data: the last command held; past the silence time-out,
    /// FAULT.
    fn hold_silent(
        &mut self,
        t: f64,
        dt: f64,
        frozen_for: Option<f64>,
        fresh: bool,
    ) -> ServoSample {
        self.silent += 1;
        self.stale_cycles += 1;
        // Measured on the run's clock: a read that blocks for its own time-out makes a
        // cycle longer than dt, and counting cycles would under-state the silence.
        if self.silent_since.is_nan() {
            // From the cycle before this one (the backend had its period to answer), but
            // not before the last fresh reading.
            self.silent_since = (t - dt).max(self.last_fresh_t);
        }
        // Frozen data is silence since the reading stopped changing.
        let silent_time = match frozen_for {
            Some(f) => f,
            None => t - self.silent_since,
        };
        if silent_time >= self.config.silent_timeout - 1e-9 {
            let msg = match frozen_for {
                Some(f) => format!(
                    "backend `{}`: data frozen: the same reading on every channel for {:.1} ms while the setpoint moved by more than half its tracking tolerance, over its {:.1} ms time-out",
                    self.backend.name(),
                    f * 1e3,
                    self.config.frozen_timeout * 1e3
                ),
                None => format!(
                    "backend `{}` silent for {:.1} ms ({} cycles without fresh data), over its {:.1} ms time-out",
                    self.backend.name(),
                    silent_time * 1e3,
                    self.silent,
                    self.config.silent_timeout * 1e3
                ),
            };
            self.raise(t, msg);
            self.zero_motion();
        } else {
            self.cmd = self.last_cmd;
        }
        self.write(t);
        ServoSample {
            state: self.state,
            fresh,
            held: self.silent >= self.config.silent_hold_cycles,
        }
    }

    /// The FAULT message of a joint whose encoder jumped more than it may in one cycle.
    #[inline]
    fn encoder_jump(&self) -> Option<String> {
        if !self.have_prev {
            return None;
        }
        (0..self.n).find_map(|j| {
            let jump = (self.pos[j] - self.prev_pos[j]).abs();
            (jump > self.config.max_jump[j]).then(|| {
                let m = self.config.motions[j];
                format!(
                    "joint `{}`: encoder jumped from {} to {} in one cycle (|Δ| = {:e} > {:e} {} allowed)",
                    self.config.names[j],
                    m.show(self.prev_pos[j]),
                    m.show(self.pos[j]),
                    jump,
                    self.config.max_jump[j],
                    m.unit()
                )
            })
        })
    }

    /// Setpoint: the optimizer's segment (held after a silence), clamped to the joint
    /// limits whatever it says, and the reference rates into `vref`; false when a value is
    /// not finite.
    #[inline]
    fn take_setpoint(
        &mut self,
        t: f64,
        segment: &Segment,
        resumed_after_hold: bool,
        vref: &mut [f64; MAX_DOF],
    ) -> bool {
        let mut ok = true;
        for j in 0..self.n {
            let (s, v) = if resumed_after_hold {
                (self.setpoint[j], 0.0)
            } else {
                segment.at(j, t)
            };
            let s = s.clamp(self.config.lower[j], self.config.upper[j]);
            if !s.is_finite() || !v.is_finite() {
                ok = false;
            }
            self.setpoint[j] = s;
            vref[j] = v;
        }
        ok
    }

    /// The FAULT message of the first joint past its tracking tolerance (the largest
    /// errors recorded up to it).
    #[inline]
    fn tracking_fault(&mut self) -> Option<String> {
        for j in 0..self.n {
            let e = self.setpoint[j] - self.pos[j];
            self.max_tracking_error[j] = self.max_tracking_error[j].max(e.abs());
            if e.abs() > self.config.tracking_tolerance[j] {
                let m = self.config.motions[j];
                return Some(format!(
                    "joint `{}`: tracking error: setpoint {}, measured {} (|e| = {:e} > tolerance {:e} {})",
                    self.config.names[j],
                    m.show(self.setpoint[j]),
                    m.show(self.pos[j]),
                    e.abs(),
                    self.config.tracking_tolerance[j],
                    m.unit()
                ));
            }
        }
        None
    }
}
