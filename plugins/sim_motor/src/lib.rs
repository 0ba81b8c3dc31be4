//! `sim_motor`: simulated DC motors behind voltage amplifiers and shaft encoders, as a
//! Fulcrum effort backend. It stands in for the hardware of Kapoor, Simaan & Taylor
//! (2005): plain amplifiers (LoPoMoCo cards, voltage output) driven by a 1 kHz software
//! PID servo in the host that reads incremental encoders. The runtime writes one voltage
//! per channel each servo period and reads back encoder-based positions and velocities.
//!
//! One channel per chain joint ([`Space::Joint`]). Each channel is a permanent-magnet DC
//! motor, a gearbox (or lead screw) with optional backlash, and an encoder on the motor
//! shaft. With ω the motor speed, θ the motor angle, V the applied voltage:
//!
//! - amplifier: `V = clamp(command, ±voltage_limit)` while active, `V = 0` while inactive
//!   (the amplifier holds 0 V, so the back-EMF still brakes the motor);
//! - armature: `i = (V − K_e ω) / R`, with `K_e = K_t` (SI units make the back-EMF and
//!   torque constants the same number). Inductance is neglected: the electrical time
//!   constant L/R of a small motor is ~0.1 ms, well below the 1 ms servo period and the
//!   ~5 ms mechanical time constant, so the current is at its quasi-static value;
//! - rotor: `J ω̇ = K_t i − b ω − τ_c sign(ω)` with `J = rotor_inertia + load/N²`
//!   (the joint-side load reflected through the gear ratio N). Coulomb friction has a
//!   stiction rule: at rest the motor stays exactly at rest while the driving torque
//!   `K_t V / R` is at most τ_c, and a moving motor that decelerates through zero speed
//!   stops there (and stays unless the torque breaks it away again) instead of
//!   chattering around zero;
//! - gear: the motor's joint-equivalent position is `p = θ / N` (N in motor rad per
//!   joint rad, or per joint metre for a lead screw). Without backlash the joint is at
//!   `p`. With backlash β the joint `q` stays where it is while `|p − q| < β/2` and is
//!   dragged along once the motor pushes against one side (the "play" operator). The load
//!   is taken to be friction-dominated: it does not coast through the dead band, it stops
//!   when not pushed, and the motor meets it in a plastic impact (momentum conserved,
//!   `ω ← ω J_rotor / J`). In the dead band the motor carries only its own inertia;
//! - encoder on the motor shaft: `counts = round(θ · cpr / 2π + n)`, n Gaussian with
//!   standard deviation `noise_counts`; measured joint position `counts · 2π / (cpr · N)`
//!   and measured velocity the difference of two successive measured positions over the
//!   period, as an encoder-based servo gets them. The encoder sits on the motor, so with
//!   backlash it reports the motor side of the dead band, not the joint.
//!
//! Integration: `write` holds the voltage for the period `dt` (zero-order hold, like a
//! DAC) and advances the model over `substeps` equal sub-steps. Within a sub-step the
//! motor equation is linear with constant input and is integrated exactly (exponential
//! solution, split at a stop); the sub-steps only set how often the gear's dead band is
//! checked. The result does not depend on wall-clock time or on `t`: the same commands
//! give bit-identical readings. `read` returns the sample latched by the last `write` (or
//! by `configure`); it is never stale, since a simulated encoder has no bus to fall
//! silent, and reading twice without a write reads the same state twice (the runtime
//! reads once at activation and again at its first cycle).
//!
//! Not modelled: inductance, amplifier current limit and bandwidth, DAC resolution,
//! brush and thermal effects, cogging and torque ripple, Stribeck friction, gearbox
//! compliance and efficiency, load-side friction and gravity, hard stops at the joint
//! limits, coupling between joints (each channel's load is a constant inertia), encoder
//! index/homing (the encoder is absolute from the scene's start). Actuator-space motors
//! (e.g. the backbones of a continuum segment) need the inverse of the robot's actuator
//! map to turn actuator readings into joint positions, which the framework does not offer
//! yet; this backend therefore drives joints only.

use core::f64::consts::PI;

use fulcrum_plugin_api::prelude::*;

/// Default parameter values (SI). The motor numbers are of the order of a Ø25 mm
/// graphite-brush DC motor with a 24 V winding (e.g. a Maxon RE 25 class motor), not a
/// copy of one datasheet: mechanical time constant ≈ 5 ms, breakaway ≈ 0.1 V.
pub mod defaults {
    /// Rotor inertia, kg·m².
    pub const ROTOR_INERTIA: f64 = 1.2e-6;
    /// Joint-side load inertia of angular joints, kg·m².
    pub const LOAD_INERTIA: f64 = 0.0;
    /// Joint-side load mass of linear joints, kg.
    pub const LOAD_MASS: f64 = 0.0;
    /// Viscous friction at the motor, N·m·s/rad.
    pub const VISCOUS: f64 = 1.0e-6;
    /// Coulomb friction at the motor (motor and gearhead together), N·m.
    pub const COULOMB: f64 = 1.0e-3;
    /// Torque constant K_t = back-EMF constant K_e, N·m/A.
    pub const TORQUE_CONSTANT: f64 = 0.0235;
    /// Terminal resistance, Ω.
    pub const RESISTANCE: f64 = 2.3;
    /// Amplifier output limit, V.
    pub const VOLTAGE_LIMIT: f64 = 12.0;
    /// Motor rad per joint rad for angular joints (a 100:1 gearhead).
    pub const GEAR_RATIO: f64 = 100.0;
    /// Motor rad per joint metre for linear joints: a directly driven lead screw of 2 mm
    /// lead (2π rad per 2 mm).
    pub const SCREW_RATIO: f64 = 2.0 * core::f64::consts::PI / 0.002;
    /// Encoder counts per motor revolution (500 lines, quadrature).
    pub const COUNTS_PER_REV: u32 = 2000;
    /// Dead band of angular joints, rad.
    pub const BACKLASH: f64 = 0.0;
    /// Dead band of linear joints, m.
    pub const BACKLASH_LINEAR: f64 = 0.0;
    /// Encoder noise, standard deviation in counts.
    pub const NOISE_COUNTS: f64 = 0.0;
    /// Noise seed.
    pub const SEED: u64 = 1;
    /// Sub-steps per period.
    pub const SUBSTEPS: u32 = 10;
}

/// Most sub-steps per period: beyond this the dead-band check gains nothing and the
/// period's cost grows without bound.
pub const MAX_SUBSTEPS: u32 = 10_000;

/// The model's parameters, shared by every channel (SI units). The field docs are the
/// parameters' descriptions (`fulcrum plugins --describe sim_motor`).
#[derive(Clone, Debug, PartialEq, ParamSet)]
pub struct MotorParams {
    /// rotor inertia (motor side)
    #[param(unit = "kg*m^2", default = defaults::ROTOR_INERTIA, positive)]
    pub rotor_inertia: f64,
    /// load inertia on the joint side of angular joints, reflected as J/N²
    #[param(unit = "kg*m^2", default = defaults::LOAD_INERTIA, min = 0.0)]
    pub load_inertia: f64,
    /// load mass on the joint side of linear joints, reflected as m/N²
    #[param(unit = "kg", default = defaults::LOAD_MASS, min = 0.0)]
    pub load_mass: f64,
    /// viscous friction at the motor, N·m·s/rad
    #[param(unit = "N*m*s/rad", default = defaults::VISCOUS, min = 0.0)]
    pub viscous: f64,
    /// Coulomb (and stiction) friction torque at the motor
    #[param(unit = "N*m", default = defaults::COULOMB, min = 0.0)]
    pub coulomb: f64,
    /// torque constant K_t, also the back-EMF constant K_e (V·s/rad)
    #[param(unit = "N*m/A", default = defaults::TORQUE_CONSTANT, positive)]
    pub torque_constant: f64,
    /// armature terminal resistance
    #[param(unit = "ohm", default = defaults::RESISTANCE, positive)]
    pub resistance: f64,
    /// amplifier saturation: the output is clamped to ±voltage_limit
    #[param(unit = "V", default = defaults::VOLTAGE_LIMIT, positive)]
    pub voltage_limit: f64,
    /// motor rad per joint rad, angular joints
    #[param(default = defaults::GEAR_RATIO, positive)]
    pub gear_ratio: f64,
    /// motor rad per joint metre, linear joints (2π / lead for a direct lead screw)
    #[param(unit = "rad/m", default = defaults::SCREW_RATIO, positive)]
    pub screw_ratio: f64,
    /// encoder counts per motor revolution (4 × lines for quadrature)
    #[param(default = defaults::COUNTS_PER_REV, min = 1)]
    pub counts_per_rev: u32,
    /// dead band between motor and joint, angular joints (joint side)
    #[param(unit = "rad", default = defaults::BACKLASH, min = 0.0)]
    pub backlash: f64,
    /// dead band between motor and joint, linear joints (joint side)
    #[param(unit = "m", default = defaults::BACKLASH_LINEAR, min = 0.0)]
    pub backlash_linear: f64,
    /// Gaussian encoder noise, standard deviation in counts (before rounding)
    #[param(default = defaults::NOISE_COUNTS, min = 0.0)]
    pub noise_counts: f64,
    /// seed of the encoder noise (same seed, same noise)
    #[param(default = defaults::SEED)]
    pub seed: u64,
    /// integration sub-steps per servo period (dead-band checks)
    #[param(default = defaults::SUBSTEPS, min = 1, max = MAX_SUBSTEPS)]
    pub substeps: u32,
}

impl Default for MotorParams {
    fn default() -> Self {
        use defaults::*;
        MotorParams {
            rotor_inertia: ROTOR_INERTIA,
            load_inertia: LOAD_INERTIA,
            load_mass: LOAD_MASS,
            viscous: VISCOUS,
            coulomb: COULOMB,
            torque_constant: TORQUE_CONSTANT,
            resistance: RESISTANCE,
            voltage_limit: VOLTAGE_LIMIT,
            gear_ratio: GEAR_RATIO,
            screw_ratio: SCREW_RATIO,
            counts_per_rev: COUNTS_PER_REV,
            backlash: BACKLASH,
            backlash_linear: BACKLASH_LINEAR,
            noise_counts: NOISE_COUNTS,
            seed: SEED,
            substeps: SUBSTEPS,
        }
    }
}

impl MotorParams {
    /// Checks what the host's declarations check, for callers that build the parameters
    /// in Rust.
    pub fn validate(&self) -> Result<(), PluginError> {
        let positive = [
            ("rotor_inertia", self.rotor_inertia),
            ("torque_constant", self.torque_constant),
            ("resistance", self.resistance),
            ("voltage_limit", self.voltage_limit),
            ("gear_ratio", self.gear_ratio),
            ("screw_ratio", self.screw_ratio),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(PluginError::new(format!(
                    "`{name}` must be finite and > 0, got {v}"
                )));
            }
        }
        let non_negative = [
            ("load_inertia", self.load_inertia),
            ("load_mass", self.load_mass),
            ("viscous", self.viscous),
            ("coulomb", self.coulomb),
            ("backlash", self.backlash),
            ("backlash_linear", self.backlash_linear),
            ("noise_counts", self.noise_counts),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PluginError::new(format!(
                    "`{name}` must be finite and ≥ 0, got {v}"
                )));
            }
        }
        if self.counts_per_rev == 0 {
            return Err(PluginError::new("`counts_per_rev` must be ≥ 1"));
        }
        if self.substeps == 0 || self.substeps > MAX_SUBSTEPS {
            return Err(PluginError::new(format!(
                "`substeps` must be in 1..={MAX_SUBSTEPS}, got {}",
                self.substeps
            )));
        }
        Ok(())
    }
}

/// Below this motor speed (rad/s), with a torque that cannot break stiction, the motor is
/// at rest. Only reached when the drive torque equals the Coulomb torque exactly, where
/// the speed would otherwise decay towards zero for ever (into subnormal numbers).
const REST_SPEED: f64 = 1e-12;

/// Gaussian noise source: xoshiro256** seeded through splitmix64, Box–Muller with the
/// second value kept. Written here so the crate needs nothing but the plugin API, and so
/// the stream is fixed by the seed alone.
#[derive(Clone, Debug)]
struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
    fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut splitmix = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        // splitmix64 never yields four zeros in a row, so the state is valid.
        Rng {
            s: [splitmix(), splitmix(), splitmix(), splitmix()],
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), 53 bits.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal.
    fn gaussian(&mut self) -> f64 {
        if let Some(g) = self.spare.take() {
            return g;
        }
        // 1 − u is in (0, 1], so the logarithm is finite.
        let r = (-2.0 * (1.0 - self.uniform()).ln()).sqrt();
        let a = 2.0 * PI * self.uniform();
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// Per-channel constants and state.
#[derive(Clone, Debug)]
struct Channel {
    /// Motor rad per joint unit.
    ratio: f64,
    /// Inertia the motor carries alone (in the dead band), kg·m².
    inertia_free: f64,
    /// Rotor plus reflected load, kg·m².
    inertia_engaged: f64,
    /// Half the dead band, joint units.
    half_play: f64,
    /// Encoder counts per motor rad.
    counts_per_rad: f64,
    /// Joint units per count.
    quantum: f64,
    /// Motor angle, rad.
    theta: f64,
    /// Motor speed, rad/s.
    omega: f64,
    /// Joint (load-side) position, joint units.
    joint: f64,
    /// Side of the dead band the motor is pushing against: +1 (driving the joint
    /// forward), −1, or 0 (not in contact).
    contact: i8,
    /// Voltage applied during the last period, V.
    volts: f64,
    /// Last encoder sample, counts.
    counts: f64,
    /// Measured joint position, joint units.
    measured: f64,
    /// Measured joint velocity, joint units per s.
    velocity: f64,
    rng: Rng,
}

/// Model constants common to all channels, precomputed.
#[derive(Clone, Copy, Debug)]
struct Shared {
    /// K_t / R: stall torque per volt, N·m/V.
    torque_per_volt: f64,
    /// K_t K_e / R + b: the speed-proportional torque, N·m·s/rad.
    damping: f64,
    /// τ_c, N·m.
    coulomb: f64,
    /// Encoder noise, counts.
    noise: f64,
}

impl Channel {
    /// The inertia seen by a motor turning in direction `dir`: the load is coupled when
    /// there is no play, or when the motor pushes against the side it is in contact with.
    fn inertia(&self, dir: f64) -> f64 {
        if self.half_play == 0.0 || (self.contact != 0 && dir == f64::from(self.contact)) {
            self.inertia_engaged
        } else {
            self.inertia_free
        }
    }

    /// Advances the motor by `h` seconds under the drive torque `drive = K_t V / R`.
    ///
    /// With the Coulomb sign fixed, `J ω̇ = drive − τ_c s − c ω` is linear with constant
    /// input, so `ω(t) = ω∞ + (ω0 − ω∞) e^(−t/T)`, `T = J / c`, integrates exactly. A
    /// segment ends early where the speed reaches zero; the motor then sticks, or breaks
    /// away the other way, for the rest of the sub-step.
    fn advance_motor(&mut self, m: &Shared, drive: f64, h: f64) {
        let mut left = h;
        // At most a stop followed by a reversal: starting from rest the speed moves
        // monotonically towards ω∞, which has the direction of motion, so it cannot stop
        // again within the same sub-step.
        for _ in 0..3 {
            let dir = if self.omega > 0.0 {
                1.0
            } else if self.omega < 0.0 {
                -1.0
            } else if drive > m.coulomb {
                1.0
            } else if drive < -m.coulomb {
                -1.0
            } else {
                // Stiction holds: not a single rad of motion.
                return;
            };
            let tc = self.inertia(dir) / m.damping;
            let w_inf = (drive - m.coulomb * dir) / m.damping;
            let w0 = self.omega;
            if w0 != 0.0 && w_inf * dir < 0.0 {
                // Decelerating towards a speed of the other sign: it passes zero at
                // e^(−t/T) = −ω∞ / (ω0 − ω∞), a ratio in (0, 1).
                let ratio = -w_inf / (w0 - w_inf);
                let t_stop = -tc * ratio.ln();
                if t_stop < left {
                    self.theta += w_inf * t_stop + (w0 - w_inf) * tc * (1.0 - ratio);
                    self.omega = 0.0;
                    left -= t_stop;
                    continue;
                }
            }
            // exp_m1 keeps 1 − e^(−h/T) accurate when h ≪ T.
            let one_minus_decay = -(-left / tc).exp_m1();
            self.theta += w_inf * left + (w0 - w_inf) * tc * one_minus_decay;
            let w = w_inf + (w0 - w_inf) * (1.0 - one_minus_decay);
            // A change of sign is a stop, handled above; rounding must not fake one.
            self.omega = if w * dir < 0.0 { 0.0 } else { w };
            if self.omega.abs() < REST_SPEED && drive.abs() <= m.coulomb {
                self.omega = 0.0;
            }
            return;
        }
    }

    /// Moves the joint after the motor moved from joint-equivalent position `p_before`.
    fn update_joint(&mut self, p_before: f64) {
        let p = self.theta / self.ratio;
        if self.half_play == 0.0 {
            self.joint = p;
            return;
        }
        let was = self.contact;
        if self.joint < p - self.half_play {
            self.joint = p - self.half_play;
            self.contact = 1;
        } else if self.joint > p + self.half_play {
            self.joint = p + self.half_play;
            self.contact = -1;
        } else if (p - p_before) * f64::from(self.contact) < 0.0 {
            // Moving away from the side it was pushing: now inside the dead band.
            self.contact = 0;
        }
        if was != self.contact && self.contact != 0 && self.omega * f64::from(self.contact) > 0.0 {
            // The motor meets the (resting) load: a plastic impact conserves momentum.
            self.omega *= self.inertia_free / self.inertia_engaged;
        }
    }

    /// Latches a new encoder sample; `dt` is the time since the previous one.
    fn sample(&mut self, noise: f64, dt: f64) {
        let mut c = self.theta * self.counts_per_rad;
        if noise > 0.0 {
            c += noise * self.rng.gaussian();
        }
        self.counts = c.round();
        let measured = self.counts * self.quantum;
        self.velocity = if dt > 0.0 {
            (measured - self.measured) / dt
        } else {
            0.0
        };
        self.measured = measured;
    }
}

/// The simulated motors of one chain.
#[derive(Debug)]
pub struct SimMotor {
    params: MotorParams,
    shared: Shared,
    channels: Vec<Channel>,
    active: bool,
}

impl SimMotor {
    /// A backend with the given parameters; it has no channels until
    /// [`Backend::configure`].
    pub fn new(params: MotorParams) -> Result<Self, PluginError> {
        params.validate()?;
        let shared = Shared {
            torque_per_volt: params.torque_constant / params.resistance,
            // K_e = K_t in SI units.
            damping: params.torque_constant * params.torque_constant / params.resistance
                + params.viscous,
            coulomb: params.coulomb,
            noise: params.noise_counts,
        };
        Ok(SimMotor {
            params,
            shared,
            channels: Vec::new(),
            active: false,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &MotorParams {
        &self.params
    }

    /// Number of channels (0 before `configure`).
    pub fn channels(&self) -> usize {
        self.channels.len()
    }

    /// Whether the amplifiers are enabled.
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// True joint (load-side) position of channel `ch`, SI: what the encoder does not see.
    pub fn true_position(&self, ch: usize) -> f64 {
        self.channels[ch].joint
    }

    /// True motor angle of `ch` expressed in joint units (θ / N): equal to
    /// [`SimMotor::true_position`] without backlash.
    pub fn true_motor_position(&self, ch: usize) -> f64 {
        let c = &self.channels[ch];
        c.theta / c.ratio
    }

    /// True motor angle of `ch`, rad.
    pub fn motor_angle(&self, ch: usize) -> f64 {
        self.channels[ch].theta
    }

    /// True motor speed of `ch`, rad/s.
    pub fn motor_speed(&self, ch: usize) -> f64 {
        self.channels[ch].omega
    }

    /// Voltage the amplifier applied over the last period (after saturation and the
    /// enable), V.
    pub fn applied_voltage(&self, ch: usize) -> f64 {
        self.channels[ch].volts
    }

    /// Armature current at the end of the last period, A.
    pub fn current(&self, ch: usize) -> f64 {
        let c = &self.channels[ch];
        (c.volts - self.params.torque_constant * c.omega) / self.params.resistance
    }

    /// Motor rad per joint unit of `ch` (gear or screw ratio by the joint's motion).
    pub fn ratio(&self, ch: usize) -> f64 {
        self.channels[ch].ratio
    }

    /// One encoder count of `ch` in joint units: 2π / (cpr · N).
    pub fn quantum(&self, ch: usize) -> f64 {
        self.channels[ch].quantum
    }

    /// The last encoder sample of `ch`, counts.
    pub fn encoder_counts(&self, ch: usize) -> i64 {
        self.channels[ch].counts as i64
    }
}

impl Plugin for SimMotor {
    const NAME: &'static str = "sim_motor";
    const DESCRIPTION: &'static str =
        "simulated DC motors, gears and encoders behind voltage amplifiers (effort backend)";
    const PARAMS: &'static [ParamDecl] = MotorParams::DECLS;

    fn create(params: &Params<'_>) -> Result<Self, PluginError> {
        SimMotor::new(MotorParams::read(params)?)
    }
}

impl Backend for SimMotor {
    fn configure(&mut self, chain: &ChainView<'_>) -> Result<BackendShape, PluginError> {
        let n = chain.dof();
        if n == 0 {
            return Err(PluginError::new("the chain has no joints to drive"));
        }
        let p = &self.params;
        let cpr = f64::from(p.counts_per_rev);
        let mut channels = Vec::with_capacity(n);
        for i in 0..n {
            let joint = chain.joint(i);
            let (ratio, load, play) = match joint.motion {
                Motion::Angular => (p.gear_ratio, p.load_inertia, p.backlash),
                Motion::Linear => (p.screw_ratio, p.load_mass, p.backlash_linear),
            };
            let start = chain.start(i);
            if !start.is_finite() {
                return Err(PluginError::new(format!(
                    "start position of joint `{}` is not finite ({start})",
                    joint.name
                )));
            }
            let mut c = Channel {
                ratio,
                inertia_free: p.rotor_inertia,
                inertia_engaged: p.rotor_inertia + load / (ratio * ratio),
                half_play: 0.5 * play,
                counts_per_rad: cpr / (2.0 * PI),
                quantum: 2.0 * PI / (cpr * ratio),
                theta: start * ratio,
                omega: 0.0,
                // With play the motor starts in the middle of the dead band.
                joint: start,
                contact: 0,
                volts: 0.0,
                counts: 0.0,
                measured: 0.0,
                velocity: 0.0,
                // One stream per channel, so channel i's noise does not depend on how
                // many channels there are.
                rng: Rng::new(p.seed ^ (i as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)),
            };
            c.sample(self.shared.noise, 0.0);
            channels.push(c);
        }
        self.channels = channels;
        Ok(BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Effort,
            channels: n,
            // A simulation: lockstep on the virtual clock is exact and safe.
            hardware: false,
        })
    }

    fn activate(&mut self) -> Result<(), PluginError> {
        self.active = true;
        Ok(())
    }

    fn deactivate(&mut self) -> Result<(), PluginError> {
        self.active = false;
        Ok(())
    }

    fn read(&mut self, _t: f64, _dt: f64, out: &mut Measurement<'_>) -> Result<(), PluginError> {
        let n = self.channels.len();
        if out.position.len() != n || out.velocity.len() != n {
            return Err(PluginError::new(format!(
                "sim_motor has {n} channels, the measurement buffers hold {} positions and {} velocities",
                out.position.len(),
                out.velocity.len()
            )));
        }
        for ((c, pos), vel) in self
            .channels
            .iter()
            .zip(out.position.iter_mut())
            .zip(out.velocity.iter_mut())
        {
            *pos = c.measured;
            *vel = c.velocity;
        }
        // The encoders were sampled by the last write; a second read without a write in
        // between reads the same, still current, state. There is no bus to fall silent.
        out.stale = false;
        Ok(())
    }

    fn write(&mut self, _t: f64, dt: f64, command: &[f64]) -> Result<(), PluginError> {
        let n = self.channels.len();
        if command.len() != n {
            return Err(PluginError::new(format!(
                "sim_motor has {n} channels, got {} commands",
                command.len()
            )));
        }
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(PluginError::new(format!(
                "the period must be finite and ≥ 0, got {dt}"
            )));
        }
        if let Some(i) = command.iter().position(|v| !v.is_finite()) {
            // A NaN voltage would poison the state for good; refuse it as a fault.
            return Err(PluginError::new(format!(
                "voltage command of channel {i} is not finite ({})",
                command[i]
            )));
        }
        let limit = self.params.voltage_limit;
        let substeps = self.params.substeps;
        let h = dt / f64::from(substeps);
        let shared = self.shared;
        for (c, &v) in self.channels.iter_mut().zip(command) {
            c.volts = if self.active {
                v.clamp(-limit, limit)
            } else {
                0.0
            };
            if dt == 0.0 {
                // No time passes: the new voltage only holds from now on.
                continue;
            }
            let drive = shared.torque_per_volt * c.volts;
            for _ in 0..substeps {
                let p_before = c.theta / c.ratio;
                c.advance_motor(&shared, drive, h);
                c.update_joint(p_before);
            }
            c.sample(shared.noise, dt);
        }
        Ok(())
    }
}

export_plugin!(backend SimMotor);
