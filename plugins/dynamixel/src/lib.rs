//! A Fulcrum hardware backend for ROBOTIS Dynamixel X-series servos (XL430, XM430,
//! XH540, XC330, …) on one serial bus, Protocol 2.0, in position mode: each channel is one
//! servo driving one joint of the chain; the runtime sends joint positions in SI units and
//! reads back positions and velocities, the servos closing their own position loops.
//!
//! Each real-time cycle costs exactly one SYNC READ (Present Velocity and Present
//! Position, addresses 128..136, of every servo) in `read` and one SYNC WRITE (Goal
//! Position, 116) in `write`; neither allocates nor waits longer than the `timeout`
//! parameter per transaction (a fault adds one bounded READ). A servo that does not
//! answer in time makes the reading stale (the runtime counts silent cycles); a servo
//! raising its alert bit is a fault whose message names the ID and the hardware error
//! bits. See README.md for the parameters, the unit conversion and the bus budget.
//!
//! Not for: velocity, current or PWM control; Protocol 1.0 servos (AX, MX with 1.0
//! firmware) or the XL-320 (another control table); several buses in one instance (use
//! one instance per port);
//! setting IDs, baud rates or EEPROM limits (use DYNAMIXEL Wizard); smoothing commands
//! (the servo follows each goal as fast as its Profile Velocity allows).
//!
//! The protocol work is the `dynamixel2` crate's. Its convenience `sync_read*` calls
//! allocate and wait ≥ 34 ms per missing servo, so the real-time path is built on its
//! lower-level `write_instruction` and `read_status_response_deadline` instead.

mod convert;
mod link;
mod models;

pub use convert::{Conversion, VELOCITY_UNIT};
pub use models::{hardware_error_names, status_error_name, x_series_name, X_SERIES_MODELS};

use std::time::{Duration, Instant};

use dynamixel2::instructions::{instruction_id, packet_id, SyncWriteData};
use dynamixel2::serial2::SerialPort;
use dynamixel2::{Bus, ReadError};
use fulcrum_plugin_api::prelude::*;
use link::{DxlBus, TxError};

/// Control-table addresses used (the same on every X-series servo).
pub mod address {
    /// Model Number (2 bytes).
    pub const MODEL_NUMBER: u16 = 0;
    /// Operating Mode (1, EEPROM).
    pub const OPERATING_MODE: u16 = 11;
    /// Max Position Limit (4, EEPROM).
    pub const MAX_POSITION_LIMIT: u16 = 48;
    /// Min Position Limit (4, EEPROM).
    pub const MIN_POSITION_LIMIT: u16 = 52;
    /// Torque Enable (1).
    pub const TORQUE_ENABLE: u16 = 64;
    /// Hardware Error Status (1).
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
    /// Goal Position (4, signed).
    pub const GOAL_POSITION: u16 = 116;
    /// Present Velocity (4, signed), immediately followed by Present Position.
    pub const PRESENT_VELOCITY: u16 = 128;
    /// Present Position (4, signed).
    pub const PRESENT_POSITION: u16 = 132;
}

/// Operating Mode values that take Goal Position.
pub mod mode {
    /// Position control within the position limits.
    pub const POSITION: u8 = 3;
    /// Multi-turn position control.
    pub const EXTENDED_POSITION: u8 = 4;
    /// Current-based position control.
    pub const CURRENT_BASED_POSITION: u8 = 5;
}

/// Goal Position range in extended position mode (e-Manual: ±1,048,575 ticks).
pub const EXTENDED_POSITION_RANGE: i32 = 1_048_575;

/// The shortest wait for an answer in configure, activate and deactivate (longer when
/// `timeout` is): ROBOTIS' SDK allows 34 ms plus the transfer time.
pub const SETUP_TIMEOUT: Duration = Duration::from_millis(50);

/// What a sync read's replies raised: the first servo with its alert bit set, and the
/// first refusal (servo, error byte).
type Replies = (Option<usize>, Option<(usize, u8)>);

/// Bytes read per servo each cycle: Present Velocity and Present Position.
const STATE_BYTES: u16 = 8;
/// How long the one more look at the port after a missed deadline may take: under a
/// millisecond, the serial layer's resolution, is a poll that does not wait.
const GRACE: Duration = Duration::from_micros(900);
const NO_CHANNEL: usize = usize::MAX;

/// The validated parameters of one instance.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Serial device, e.g. `/dev/ttyUSB0`.
    pub port: String,
    /// Baud rate (the servos' Baud Rate item must match).
    pub baud: u32,
    /// Longest wait for the answers of one transaction.
    pub timeout: Duration,
    /// Dynamixel ID of each servo, one per channel.
    pub ids: Vec<u8>,
    /// Chain joint of each ID (same length), or empty: the chain's joints in order.
    pub joints: Vec<String>,
    /// Ticks per motor revolution.
    pub ticks_per_rev: u32,
    /// Per ID (or empty: all 1): motor rad per joint unit.
    pub gear_ratio: Vec<f64>,
    /// Per ID (or empty: all 2048): ticks at joint zero.
    pub zero_offset: Vec<f64>,
    /// Per ID (or empty: all +1): ±1.
    pub direction: Vec<f64>,
}

/// Takes the serial port for this process alone: an advisory `flock` that a second
/// Fulcrum run (or any program that locks the port, as minicom and pyserial's exclusive
/// mode do) is refused by, and `TIOCEXCL`, which makes the kernel refuse any further open
/// of the device by an unprivileged process. Two runs on one bus would interleave their
/// packets and fight over the servos: the second is refused here, before it writes a byte.
#[cfg(unix)]
fn lock_exclusively(serial: &SerialPort, port: &str) -> Result<(), PluginError> {
    use std::os::unix::io::AsRawFd;
    let fd = serial.as_raw_fd();
    // SAFETY: `fd` is the open descriptor of `serial`, alive for the call.
    if unsafe { libc::flock(fd, libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(PluginError::new(
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                format!(
                    "serial port {port} is in use: another process holds it (a second Fulcrum \
                     run on the same bus?); stop that one first"
                )
            } else {
                format!("serial port {port}: cannot lock it: {e}")
            },
        ));
    }
    // SAFETY: as above; TIOCEXCL takes no argument.
    if unsafe { libc::ioctl(fd, libc::TIOCEXCL) } != 0 {
        return Err(PluginError::new(format!(
            "serial port {port}: cannot make it exclusive (TIOCEXCL): {}",
            std::io::Error::last_os_error()
        )));
    }
    Ok(())
}

#[cfg(not(unix))]
fn lock_exclusively(_serial: &SerialPort, _port: &str) -> Result<(), PluginError> {
    Ok(())
}

/// The scene's parameters as declared; [`Config::from_params`] turns them into a
/// [`Config`] (IDs as bytes, joint names as a list, the timeout as a duration).
#[derive(Clone, Debug, PartialEq, ParamSet)]
pub struct DynamixelParams {
    /// serial device of the bus, e.g. "/dev/ttyUSB0"
    pub port: String,
    /// baud rate; the servos' Baud Rate (8) must match
    #[param(default = 1_000_000, min = 9600, max = 10_500_000)]
    pub baud: u32,
    /// longest wait for the answers of one bus transaction (≥ 1 ms)
    #[param(unit = "s", default = 0.005, min = 0.001, max = 1.0)]
    pub timeout: f64,
    /// Dynamixel ID (0..252) of each servo, one per channel
    #[param(min = 0, max = 252)]
    pub ids: Vec<f64>,
    /// comma-separated chain joint of each ID; empty: the chain's joints in order
    #[param(default = "")]
    pub joints: String,
    /// encoder ticks per motor revolution
    #[param(default = 4096, min = 1, max = 16_777_216)]
    pub ticks_per_rev: u32,
    /// per ID: motor rad per joint unit (rad/rad, or rad/m for a linear joint); empty: all 1
    #[param(default = [])]
    pub gear_ratio: Vec<f64>,
    /// per ID: Present Position ticks at joint zero; empty: all 2048
    #[param(default = [])]
    pub zero_offset: Vec<f64>,
    /// per ID: 1 or -1, sign between motor angle and joint; empty: all 1
    #[param(default = [])]
    pub direction: Vec<f64>,
}

/// Default `zero_offset`: the middle of the 0..4095 range of position mode, so that the
/// joint spans ±π around the horn's middle position.
pub const DEFAULT_ZERO_OFFSET: f64 = 2048.0;

impl Config {
    /// A configuration with every optional parameter at its default.
    pub fn new(port: impl Into<String>, ids: Vec<u8>) -> Self {
        Config {
            port: port.into(),
            baud: 1_000_000,
            timeout: Duration::from_millis(5),
            ids,
            joints: Vec::new(),
            ticks_per_rev: 4096,
            gear_ratio: Vec::new(),
            zero_offset: Vec::new(),
            direction: Vec::new(),
        }
    }

    /// Reads the host-validated parameters.
    pub fn from_params(params: &Params<'_>) -> Result<Self, PluginError> {
        let p = DynamixelParams::read(params)?;
        let mut ids = Vec::new();
        for &v in &p.ids {
            if v.fract() != 0.0 || !(0.0..=252.0).contains(&v) {
                return Err(PluginError::new(format!(
                    "`ids`: {v} is not a Dynamixel ID (a whole number 0..=252)"
                )));
            }
            ids.push(v as u8);
        }
        let joints = p
            .joints
            .split(',')
            .map(str::trim)
            .map(String::from)
            .collect::<Vec<_>>();
        // "" splits into one empty name: that is the "chain order" default.
        let joints = if joints.len() == 1 && joints[0].is_empty() {
            Vec::new()
        } else {
            joints
        };
        let config = Config {
            port: p.port,
            baud: p.baud,
            timeout: {
                let t = p.timeout;
                Duration::try_from_secs_f64(t)
                    .map_err(|_| PluginError::new(format!("`timeout`: {t} s is not a duration")))?
            },
            ids,
            joints,
            ticks_per_rev: p.ticks_per_rev,
            gear_ratio: p.gear_ratio,
            zero_offset: p.zero_offset,
            direction: p.direction,
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks what the host's declarations cannot: lengths, uniqueness, signs.
    pub fn validate(&self) -> Result<(), PluginError> {
        let err = |m: String| Err(PluginError::new(m));
        let n = self.ids.len();
        if self.port.trim().is_empty() {
            return err("`port` is empty: give the serial device, e.g. \"/dev/ttyUSB0\"".into());
        }
        if n == 0 {
            return err("`ids` is empty: give one Dynamixel ID per channel".into());
        }
        for (i, id) in self.ids.iter().enumerate() {
            if *id > 252 {
                return err(format!("`ids`: {id} is not a Dynamixel ID (0..=252)"));
            }
            if self.ids[..i].contains(id) {
                return err(format!("`ids`: ID {id} is listed twice"));
            }
        }
        if self.baud == 0 {
            return err("`baud` must be positive".into());
        }
        if self.timeout < Duration::from_millis(1) {
            return err(format!(
                "`timeout` {:?} is below 1 ms, the serial layer's resolution",
                self.timeout
            ));
        }
        if self.ticks_per_rev == 0 {
            return err("`ticks_per_rev` must be positive".into());
        }
        if !self.joints.is_empty() {
            if self.joints.len() != n {
                return err(format!(
                    "`joints` names {} joints but `ids` has {n} IDs: give one joint per ID",
                    self.joints.len()
                ));
            }
            for (i, j) in self.joints.iter().enumerate() {
                if j.is_empty() {
                    return err(format!("`joints`: entry {} is empty", i + 1));
                }
                if self.joints[..i].contains(j) {
                    return err(format!("`joints`: joint `{j}` is listed twice"));
                }
            }
        }
        for (name, v) in [
            ("gear_ratio", &self.gear_ratio),
            ("zero_offset", &self.zero_offset),
            ("direction", &self.direction),
        ] {
            if !v.is_empty() && v.len() != n {
                return err(format!(
                    "`{name}` has {} values but `ids` has {n} IDs: give one per ID, or none",
                    v.len()
                ));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return err(format!("`{name}`: {x} is not a finite number"));
            }
        }
        if let Some(g) = self.gear_ratio.iter().find(|g| **g <= 0.0) {
            return err(format!(
                "`gear_ratio`: {g} must be positive (use `direction` to reverse a joint)"
            ));
        }
        if let Some(d) = self.direction.iter().find(|d| **d != 1.0 && **d != -1.0) {
            return err(format!("`direction`: {d} must be 1 or -1"));
        }
        Ok(())
    }

    fn conversion(&self, i: usize) -> Conversion {
        Conversion {
            ticks_per_rev: self.ticks_per_rev as f64,
            gear_ratio: self.gear_ratio.get(i).copied().unwrap_or(1.0),
            zero_offset: self
                .zero_offset
                .get(i)
                .copied()
                .unwrap_or(DEFAULT_ZERO_OFFSET),
            direction: self.direction.get(i).copied().unwrap_or(1.0),
        }
    }
}

/// One servo, in channel order.
#[derive(Clone, Debug)]
struct Channel {
    id: u8,
    joint: usize,
    joint_name: String,
    conv: Conversion,
    /// Goal Position range, ticks (from the servo's mode and limits at activate).
    lo: i32,
    hi: i32,
}

/// The backend: one serial bus of X-series servos in position mode.
pub struct Dynamixel {
    config: Config,
    bus: Option<DxlBus>,
    channels: Vec<Channel>,
    /// IDs in channel order (the order of the sync read and sync write).
    ids: Vec<u8>,
    /// Channel of each ID, or `NO_CHANNEL`.
    channel_of: [usize; 256],
    active: bool,
    // Real-time buffers, sized at configure.
    fresh: Vec<bool>,
    raw_position: Vec<i32>,
    raw_velocity: Vec<i32>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    goal: Vec<i32>,
}

impl Dynamixel {
    /// An unconfigured instance (no port opened yet).
    pub fn new(config: Config) -> Result<Self, PluginError> {
        config.validate()?;
        Ok(Dynamixel {
            config,
            bus: None,
            channels: Vec::new(),
            ids: Vec::new(),
            channel_of: [NO_CHANNEL; 256],
            active: false,
            fresh: Vec::new(),
            raw_position: Vec::new(),
            raw_velocity: Vec::new(),
            position: Vec::new(),
            velocity: Vec::new(),
            goal: Vec::new(),
        })
    }

    /// The parameters.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// After configure: the Dynamixel ID of each channel.
    pub fn channel_ids(&self) -> &[u8] {
        &self.ids
    }

    /// After configure: the chain joint index of each channel. Channels are in chain
    /// order, so when every joint has a servo channel `i` is joint `i`.
    pub fn channel_joints(&self) -> Vec<usize> {
        self.channels.iter().map(|c| c.joint).collect()
    }

    /// After configure: the unit conversion of each channel.
    pub fn channel_conversions(&self) -> Vec<Conversion> {
        self.channels.iter().map(|c| c.conv).collect()
    }

    /// After activate: the Goal Position range of each channel, ticks.
    pub fn channel_goal_ranges(&self) -> Vec<(i32, i32)> {
        self.channels.iter().map(|c| (c.lo, c.hi)).collect()
    }

    /// Maps IDs to chain joints, in chain order.
    fn map_channels(&self, chain: &ChainView<'_>) -> Result<Vec<Channel>, PluginError> {
        let cfg = &self.config;
        let names: Vec<&str> = (0..chain.dof()).map(|i| chain.joint(i).name).collect();
        let mut channels = Vec::with_capacity(cfg.ids.len());
        for (i, &id) in cfg.ids.iter().enumerate() {
            let joint = if cfg.joints.is_empty() {
                if cfg.ids.len() != names.len() {
                    return Err(PluginError::new(format!(
                        "`ids` has {} IDs but the chain has {} joints ({}): give one ID per \
                         joint, or name the joints the servos drive in `joints`",
                        cfg.ids.len(),
                        names.len(),
                        names.join(", ")
                    )));
                }
                i
            } else {
                let name = &cfg.joints[i];
                names.iter().position(|n| n == name).ok_or_else(|| {
                    PluginError::new(format!(
                        "`joints`: the chain has no joint `{name}` (for ID {id}); its joints \
                         are: {}",
                        names.join(", ")
                    ))
                })?
            };
            let info = chain.joint(joint);
            if info.motion == Motion::Linear && cfg.gear_ratio.is_empty() {
                return Err(PluginError::new(format!(
                    "joint `{}` (ID {id}) is linear: give `gear_ratio` in motor rad per m \
                     (2π / lead for a lead screw); a default of 1 rad/m would be meaningless",
                    info.name
                )));
            }
            channels.push(Channel {
                id,
                joint,
                joint_name: info.name.to_string(),
                conv: cfg.conversion(i),
                lo: i32::MIN,
                hi: i32::MAX,
            });
        }
        channels.sort_by_key(|c| c.joint);
        Ok(channels)
    }

    /// How long setup transactions wait for an answer.
    fn setup_timeout(&self) -> Duration {
        self.config.timeout.max(SETUP_TIMEOUT)
    }

    fn bus(&mut self, call: &str) -> Result<&mut DxlBus, PluginError> {
        self.bus
            .as_mut()
            .ok_or_else(|| PluginError::new(format!("{call} before configure")))
    }

    /// Torque off on every servo, trying all of them; the IDs that failed.
    fn torque_off_all(&mut self) -> Vec<String> {
        let mut failed = Vec::new();
        let t = self.setup_timeout();
        if let Some(bus) = self.bus.as_mut() {
            for &id in &self.ids {
                if let Err(e) = link::write(bus, id, address::TORQUE_ENABLE, &[0], t) {
                    failed.push(format!("ID {id}: {}", e.describe()));
                }
            }
        }
        failed
    }

    fn activate_one(&mut self, k: usize) -> Result<(), PluginError> {
        let port = self.config.port.clone();
        let t = self.setup_timeout();
        let id = self.channels[k].id;
        let bus = self.bus("activate")?;
        let ctx = |what: &str, e: TxError| {
            PluginError::new(format!(
                "activating Dynamixel ID {id} on {port}: {what}: {}",
                e.describe()
            ))
        };
        let hw = link::read_u8(bus, id, address::HARDWARE_ERROR_STATUS, t)
            .map_err(|e| ctx("reading Hardware Error Status (70)", e))?;
        if hw != 0 {
            return Err(PluginError::new(format!(
                "Dynamixel ID {id} on {port} has a hardware error: status 0x{hw:02X} ({}); \
                 fix the cause, then reboot or power-cycle the servo",
                hardware_error_names(hw)
            )));
        }
        let mut m = link::read_u8(bus, id, address::OPERATING_MODE, t)
            .map_err(|e| ctx("reading Operating Mode (11)", e))?;
        if ![
            mode::POSITION,
            mode::EXTENDED_POSITION,
            mode::CURRENT_BASED_POSITION,
        ]
        .contains(&m)
        {
            // Operating Mode is EEPROM: writable only with torque off.
            link::write(bus, id, address::TORQUE_ENABLE, &[0], t)
                .map_err(|e| ctx("disabling torque to set position mode", e))?;
            link::write(bus, id, address::OPERATING_MODE, &[mode::POSITION], t)
                .map_err(|e| ctx("setting Operating Mode (11) to position (3)", e))?;
            m = mode::POSITION;
        }
        let (lo, hi) = if m == mode::EXTENDED_POSITION {
            (-EXTENDED_POSITION_RANGE, EXTENDED_POSITION_RANGE)
        } else {
            let lo = link::read_u32(bus, id, address::MIN_POSITION_LIMIT, t)
                .map_err(|e| ctx("reading Min Position Limit (52)", e))?
                as i32;
            let hi = link::read_u32(bus, id, address::MAX_POSITION_LIMIT, t)
                .map_err(|e| ctx("reading Max Position Limit (48)", e))?
                as i32;
            (lo.min(hi), hi.max(lo))
        };
        let present = link::read_u32(bus, id, address::PRESENT_POSITION, t)
            .map_err(|e| ctx("reading Present Position (132)", e))? as i32;
        // Hold where it is: a stale Goal Position would make it jump at torque-on.
        let hold = present.clamp(lo, hi).to_le_bytes();
        link::write(bus, id, address::GOAL_POSITION, &hold, t)
            .map_err(|e| ctx("writing Goal Position (116)", e))?;
        link::write(bus, id, address::TORQUE_ENABLE, &[1], t)
            .map_err(|e| ctx("enabling torque (64)", e))?;
        let c = &mut self.channels[k];
        c.lo = lo;
        c.hi = hi;
        self.raw_position[k] = present;
        self.position[k] = c.conv.position(present);
        self.velocity[k] = 0.0;
        Ok(())
    }

    /// One SYNC READ of every servo's velocity and position.
    fn send_sync_read(&mut self) -> Result<(), PluginError> {
        let n = self.channels.len();
        let ids = &self.ids;
        let Some(bus) = self.bus.as_mut() else {
            return Err(PluginError::new("read before configure"));
        };
        bus.write_instruction(
            packet_id::BROADCAST,
            instruction_id::SYNC_READ,
            4 + n,
            |p| {
                p[0..2].copy_from_slice(&address::PRESENT_VELOCITY.to_le_bytes());
                p[2..4].copy_from_slice(&STATE_BYTES.to_le_bytes());
                p[4..].copy_from_slice(ids);
            },
        )
        .map_err(|e| PluginError::new(format!("sync read on {}: {e}", self.config.port)))
    }

    /// The servos' answers to the sync read into the raw buffers (`fresh` says whose
    /// came): the first servo that raised its alert bit, and the first refusal (servo,
    /// error byte), if any.
    fn collect_replies(&mut self) -> Result<Replies, PluginError> {
        let n = self.channels.len();
        let Some(bus) = self.bus.as_mut() else {
            return Err(PluginError::new("read before configure"));
        };
        let mut deadline = Instant::now() + self.config.timeout;
        let mut looked_again = false;
        self.fresh.fill(false);
        let mut alert = None;
        let mut refused = None;
        // Servos answer in the order of the instruction; an error reply carries no ID
        // through dynamixel2, so it is put on the next servo due.
        let mut next = 0;
        let mut replies = 0;
        while replies < n {
            replies += 1;
            match bus.read_status_response_deadline(deadline) {
                Ok(p) => {
                    let k = self.channel_of[p.packet_id() as usize];
                    let d = p.parameters();
                    if k == NO_CHANNEL || d.len() != STATE_BYTES as usize {
                        continue; // a stray packet: not an answer to this read
                    }
                    self.raw_velocity[k] = i32::from_le_bytes([d[0], d[1], d[2], d[3]]);
                    self.raw_position[k] = i32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                    self.fresh[k] = true;
                    if p.alert() && alert.is_none() {
                        alert = Some(k);
                    }
                    next = k + 1;
                }
                // The deadline passed. A thread the machine did not schedule until after
                // it may find the answers already waiting in the port's buffer: one more
                // look (under a millisecond: a poll that does not wait) before the rest
                // of this cycle's data counts as missing.
                Err(ReadError::Io(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
                    if looked_again {
                        break;
                    }
                    looked_again = true;
                    replies -= 1;
                    deadline = Instant::now() + GRACE;
                }
                Err(ReadError::Io(e)) => {
                    return Err(PluginError::new(format!(
                        "sync read on {}: {e}",
                        self.config.port
                    )))
                }
                // Line noise garbled the instruction: no data this cycle, not a fault.
                Err(ReadError::MotorError(m)) if m.error_number() == 3 => next += 1,
                Err(ReadError::MotorError(m)) => {
                    if refused.is_none() {
                        refused = Some((next.min(n - 1), m.raw));
                    }
                    next += 1;
                }
                // A corrupted packet (bad CRC, wrong instruction): that servo's data is
                // missing this cycle.
                Err(_) => {}
            }
        }
        Ok((alert, refused))
    }

    /// The fresh raw values converted to joint units, and every channel's last known
    /// values into `out` (`stale` when one of them is old).
    fn publish(&mut self, out: &mut Measurement<'_>) {
        let mut stale = false;
        for k in 0..self.channels.len() {
            if self.fresh[k] {
                let conv = &self.channels[k].conv;
                self.position[k] = conv.position(self.raw_position[k]);
                self.velocity[k] = conv.velocity(self.raw_velocity[k]);
            } else {
                // Last known values; the flag tells the runtime they are old.
                stale = true;
            }
        }
        out.position.copy_from_slice(&self.position);
        out.velocity.copy_from_slice(&self.velocity);
        out.stale = stale;
    }

    /// The fault of a servo that raised its alert bit: one more bounded READ of its
    /// Hardware Error Status for the bits. Off the normal path (allocates the message).
    fn hardware_fault(&mut self, k: usize) -> PluginError {
        let id = self.channels[k].id;
        let timeout = self.config.timeout;
        let port = &self.config.port;
        let bits = match self.bus.as_mut() {
            Some(bus) => link::read_u8(bus, id, address::HARDWARE_ERROR_STATUS, timeout)
                .map_err(|e| e.describe()),
            None => Err("not configured".to_string()),
        };
        match bits {
            Ok(b) => PluginError::new(format!(
                "Dynamixel ID {id} (joint `{}`) on {port} reports a hardware error: status \
                 0x{b:02X} ({}); a bit in its Shutdown mask switches its torque off until \
                 it is rebooted or power-cycled",
                self.channels[k].joint_name,
                hardware_error_names(b)
            )),
            Err(e) => PluginError::new(format!(
                "Dynamixel ID {id} (joint `{}`) on {port} set its alert bit (hardware \
                 error); reading Hardware Error Status (70) failed: {e}",
                self.channels[k].joint_name
            )),
        }
    }
}

impl Plugin for Dynamixel {
    const NAME: &'static str = "dynamixel";
    const DESCRIPTION: &'static str =
        "ROBOTIS Dynamixel X-series servos in position mode on one serial bus (Protocol 2.0)";
    const PARAMS: &'static [ParamDecl] = DynamixelParams::DECLS;

    fn create(params: &Params<'_>) -> Result<Self, PluginError> {
        Dynamixel::new(Config::from_params(params)?)
    }
}

impl Backend for Dynamixel {
    fn configure(&mut self, chain: &ChainView<'_>) -> Result<BackendShape, PluginError> {
        if self.active {
            let _ = self.deactivate();
        }
        // Mapping first: a scene mistake is reported without touching the hardware.
        let channels = self.map_channels(chain)?;
        // A second configure re-opens the port: the first handle (and its lock) goes first.
        self.bus = None;
        let setup_timeout = self.setup_timeout();
        let cfg = &self.config;
        let port = &cfg.port;
        let mut serial = SerialPort::open(port, cfg.baud).map_err(|e| {
            PluginError::new(format!(
                "cannot open serial port {port} at {} baud: {e}",
                cfg.baud
            ))
        })?;
        lock_exclusively(&serial, port)?;
        serial
            .set_write_timeout(cfg.timeout)
            .and_then(|_| serial.set_read_timeout(cfg.timeout))
            .map_err(|e| PluginError::new(format!("{port}: setting timeouts: {e}")))?;
        let n = channels.len();
        // Room for every answer of a sync read at once, and for a stuffed sync write.
        let read_buffer = vec![0u8; 256 + 32 * n];
        let write_buffer = vec![0u8; 64 + 8 * n];
        let mut bus = Bus::with_buffers(serial, read_buffer, write_buffer)
            .map_err(|e| PluginError::new(format!("{port}: {e}")))?;
        let mut answered = Vec::new();
        for c in &channels {
            let id = c.id;
            let model = link::ping(&mut bus, id, setup_timeout).map_err(|e| match e {
                TxError::Timeout(_) => PluginError::new(format!(
                    "no Dynamixel answered a ping for ID {id} on {port} at {} baud \
                     (IDs that answered: {:?}); check the ID, the baud rate, power and \
                     wiring",
                    cfg.baud, answered
                )),
                other => PluginError::new(format!(
                    "ping of Dynamixel ID {id} on {port} failed: {}",
                    other.describe()
                )),
            })?;
            if x_series_name(model).is_none() {
                let known: Vec<String> = X_SERIES_MODELS
                    .iter()
                    .map(|(m, name)| format!("{name} ({m})"))
                    .collect();
                return Err(PluginError::new(format!(
                    "Dynamixel ID {id} on {port} is model {model}, not an X-series position \
                     servo this backend knows; supported: {}",
                    known.join(", ")
                )));
            }
            answered.push(id);
        }
        // The first "last known" values (what a stale reading repeats) are measured ones.
        let mut start = Vec::with_capacity(n);
        for c in &channels {
            let ticks = link::read_u32(&mut bus, c.id, address::PRESENT_POSITION, setup_timeout)
                .map_err(|e| {
                    PluginError::new(format!(
                        "reading Present Position (132) of Dynamixel ID {} on {port}: {}",
                        c.id,
                        e.describe()
                    ))
                })? as i32;
            start.push(ticks);
        }
        self.ids = channels.iter().map(|c| c.id).collect();
        self.channel_of = [NO_CHANNEL; 256];
        for (k, c) in channels.iter().enumerate() {
            self.channel_of[c.id as usize] = k;
        }
        self.fresh = vec![false; n];
        self.position = channels
            .iter()
            .zip(&start)
            .map(|(c, &t)| c.conv.position(t))
            .collect();
        self.raw_position = start;
        self.raw_velocity = vec![0; n];
        self.velocity = vec![0.0; n];
        self.goal = vec![0; n];
        self.channels = channels;
        self.bus = Some(bus);
        Ok(BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Position,
            channels: n,
            // Real servos: never driven by the virtual clock.
            hardware: true,
        })
    }

    fn activate(&mut self) -> Result<(), PluginError> {
        self.bus("activate")?;
        for k in 0..self.channels.len() {
            if let Err(e) = self.activate_one(k) {
                // Leave nothing half-enabled.
                let _ = self.torque_off_all();
                return Err(e);
            }
        }
        self.active = true;
        Ok(())
    }

    fn deactivate(&mut self) -> Result<(), PluginError> {
        if self.bus.is_none() {
            return Ok(());
        }
        self.active = false;
        let failed = self.torque_off_all();
        if failed.is_empty() {
            Ok(())
        } else {
            Err(PluginError::new(format!(
                "disabling torque on {} failed for {}",
                self.config.port,
                failed.join("; ")
            )))
        }
    }

    fn read(&mut self, _t: f64, _dt: f64, out: &mut Measurement<'_>) -> Result<(), PluginError> {
        let n = self.channels.len();
        if out.position.len() != n || out.velocity.len() != n {
            return Err(PluginError::new(format!(
                "read: {} channels configured, host passed {} positions and {} velocities",
                n,
                out.position.len(),
                out.velocity.len()
            )));
        }
        self.send_sync_read()?;
        let (alert, refused) = self.collect_replies()?;
        if let Some(k) = alert {
            return Err(self.hardware_fault(k));
        }
        if let Some((k, raw)) = refused {
            return Err(PluginError::new(format!(
                "Dynamixel ID {} on {} refused the sync read of addresses 128..136 with {} \
                 (error byte 0x{raw:02X})",
                self.channels[k].id,
                self.config.port,
                status_error_name(raw & 0x7F)
            )));
        }
        self.publish(out);
        Ok(())
    }

    fn write(&mut self, _t: f64, _dt: f64, command: &[f64]) -> Result<(), PluginError> {
        let n = self.channels.len();
        if command.len() != n {
            return Err(PluginError::new(format!(
                "write: {n} channels configured, host passed {} commands",
                command.len()
            )));
        }
        for (k, (&q, c)) in command.iter().zip(&self.channels).enumerate() {
            if !q.is_finite() {
                return Err(PluginError::new(format!(
                    "command {q} for joint `{}` (ID {}) is not a number; nothing was sent",
                    c.joint_name, c.id
                )));
            }
            self.goal[k] = c.conv.ticks(q, c.lo, c.hi);
        }
        let Some(bus) = self.bus.as_mut() else {
            return Err(PluginError::new("write before configure"));
        };
        let data = self
            .ids
            .iter()
            .zip(&self.goal)
            .map(|(&motor_id, &g)| SyncWriteData {
                motor_id,
                data: g as u32,
            });
        bus.sync_write_u32(address::GOAL_POSITION, data)
            .map_err(|e| PluginError::new(format!("sync write on {}: {e}", self.config.port)))
    }
}

impl Drop for Dynamixel {
    fn drop(&mut self) {
        // A backend dropped while its servos hold torque (an error path in the host) must
        // not leave the arm stiff and unattended.
        if self.active {
            let _ = self.torque_off_all();
        }
    }
}

export_plugin!(backend Dynamixel);
