//! An emulated ROBOTIS Dynamixel bus for tests: X-series servos (the XL430-W250 control
//! table) that speak Protocol 2.0 byte for byte — header, length, CRC-16, byte stuffing,
//! status packets with error byte and alert bit — over a pseudo-terminal, so that a serial
//! client (the `dynamixel` backend plugin, the `dynamixel2` crate, the `fulcrum` binary)
//! opens a path like `/dev/pts/7` exactly as it would open `/dev/ttyUSB0`.
//!
//! What it models: PING (unicast and broadcast), READ, WRITE, REBOOT, SYNC READ/WRITE and
//! BULK READ/WRITE; access rules (read-only items, undefined addresses, partial items, the
//! EEPROM lock while torque is on, value ranges, position limits per operating mode);
//! Status Return Level; motion towards Goal Position at a finite speed (Profile Velocity,
//! capped by a configured top speed) while torque is on, integrated over wall time or a
//! time you advance by hand ([`TimeSource::Manual`]) for deterministic tests; fault
//! injection (a hardware error bit, which sets the alert bit and, per the Shutdown mask,
//! switches torque off; a silent servo). What it does not: baud rates and timing of a
//! real half-duplex line (answers come as fast as the pty carries them), return delay,
//! acceleration profiles, indirect addresses, REG_WRITE/ACTION, FACTORY_RESET, CLEAR.
//!
//! Linux only (the pty's path is found through `/proc/self/fd`).
//!
//! ```no_run
//! use fulcrum_dxl_emulator::{Emulator, ServoConfig};
//! let (emu, path) = Emulator::spawn(vec![ServoConfig::xl430(1), ServoConfig::xl430(2)])?;
//! // ... open `path` with any Dynamixel client at any baud rate ...
//! assert!(!emu.servo(1).unwrap().torque_enabled);
//! # Ok::<(), std::io::Error>(())
//! ```

pub mod bus;
pub mod protocol;
pub mod table;

pub use bus::{
    hardware_error_names, ServoConfig, ServoState, Stats, VirtualBus, VELOCITY_UNIT_TICKS_PER_S,
};

use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serial2::SerialPort;

/// Where the servos' time comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeSource {
    /// Wall time since spawn (plus any [`EmulatorHandle::advance`]).
    Wall,
    /// Only [`EmulatorHandle::advance`]: servos move exactly as far as a test says.
    Manual,
}

struct Clock {
    start: Instant,
    wall: bool,
    /// Added by `advance`, ns.
    offset_ns: AtomicU64,
}

impl Clock {
    fn now(&self) -> f64 {
        let wall = if self.wall {
            self.start.elapsed().as_secs_f64()
        } else {
            0.0
        };
        wall + self.offset_ns.load(Ordering::SeqCst) as f64 * 1e-9
    }
}

struct Shared {
    bus: Mutex<VirtualBus>,
    clock: Clock,
    stop: AtomicBool,
    /// Whether the bus thread runs at real-time priority (see [`BUS_PRIORITY`]).
    realtime: AtomicBool,
    /// The longest time the bus thread was away from its port beyond its own 10 ms poll,
    /// ns: how long the machine left the "hardware" unscheduled.
    max_stall_ns: AtomicU64,
}

/// How long the bus thread waits for bytes before it looks at its stop flag.
const POLL: Duration = Duration::from_millis(10);

/// SCHED_FIFO priority of the bus thread where the machine allows it: above a Fulcrum
/// servo's (90 in the shipped scenes), because real servos answer whatever the host is
/// doing; an emulator starved by the process it serves would report the host's load as
/// a silent bus.
pub const BUS_PRIORITY: i32 = 95;

/// Asks for SCHED_FIFO [`BUS_PRIORITY`] for the calling thread; whether it was granted.
fn raise_priority() -> bool {
    // SAFETY: sched_param is plain data; pthread_self is the calling thread.
    unsafe {
        let param = libc::sched_param {
            sched_priority: BUS_PRIORITY,
        };
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0
    }
}

impl Shared {
    fn bus(&self) -> MutexGuard<'_, VirtualBus> {
        // A panic in the bus thread must not hide what the test wants to inspect.
        self.bus.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Starts emulated buses.
pub struct Emulator;

impl Emulator {
    /// Starts a bus of `servos` on a new pseudo-terminal, with wall time. Returns the
    /// handle (the bus runs until it is dropped or stopped) and the path a client opens.
    pub fn spawn(servos: Vec<ServoConfig>) -> std::io::Result<(EmulatorHandle, PathBuf)> {
        Self::spawn_with(servos, TimeSource::Wall)
    }

    /// As [`Emulator::spawn`], with the given time source.
    pub fn spawn_with(
        servos: Vec<ServoConfig>,
        time: TimeSource,
    ) -> std::io::Result<(EmulatorHandle, PathBuf)> {
        let (mut master, slave) = SerialPort::pair()?;
        // serial2 does not expose the slave's name; Linux does, through /proc.
        let path = std::fs::read_link(format!("/proc/self/fd/{}", slave.as_raw_fd()))?;
        // Short, so the thread notices `stop` soon.
        master.set_read_timeout(POLL)?;
        let shared = Arc::new(Shared {
            bus: Mutex::new(VirtualBus::new(servos, 0.0)),
            clock: Clock {
                start: Instant::now(),
                wall: time == TimeSource::Wall,
                offset_ns: AtomicU64::new(0),
            },
            stop: AtomicBool::new(false),
            realtime: AtomicBool::new(false),
            max_stall_ns: AtomicU64::new(0),
        });
        let s = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("dxl-emulator".into())
            .spawn(move || run(&s, &master, slave))?;
        Ok((
            EmulatorHandle {
                shared,
                thread: Some(thread),
                path: path.clone(),
            },
            path,
        ))
    }
}

/// The bus thread: bytes in from the pty master, status packets out.
///
/// It keeps its own descriptor of the slave side open: otherwise the master reports a
/// hang-up whenever no client has the port open (between two tests, say).
fn run(shared: &Shared, master: &SerialPort, _slave: SerialPort) {
    shared.realtime.store(raise_priority(), Ordering::SeqCst);
    let mut buf = [0u8; 4096];
    let mut last = Instant::now();
    while !shared.stop.load(Ordering::SeqCst) {
        let res = master.read(&mut buf);
        // A wake-up later than the poll's own time-out is time the machine did not give.
        let now = Instant::now();
        let away = now.saturating_duration_since(last);
        last = now;
        let stall = away
            .saturating_sub(POLL)
            .as_nanos()
            .min(u128::from(u64::MAX)) as u64;
        shared.max_stall_ns.fetch_max(stall, Ordering::Relaxed);
        match res {
            Ok(0) => {}
            Ok(n) => {
                let now = shared.clock.now();
                let reply = shared.bus().receive(now, &buf[..n]);
                if !reply.is_empty() && master.write_all(&reply).is_err() {
                    return;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            // EIO while a client re-opens the slave, EAGAIN after a spurious wake-up.
            Err(_) => std::thread::sleep(Duration::from_millis(2)),
        }
    }
}

/// Controls a running emulated bus: inspection and fault injection. Dropping it stops
/// the bus.
pub struct EmulatorHandle {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    path: PathBuf,
}

impl EmulatorHandle {
    /// The pty path clients open.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The longest the bus thread went unscheduled beyond its 10 ms poll since spawn: on a
    /// machine that starves it, what a client sees as silence of the bus.
    pub fn max_stall(&self) -> Duration {
        Duration::from_nanos(self.shared.max_stall_ns.load(Ordering::Relaxed))
    }
    /// Whether the bus thread got real-time priority ([`BUS_PRIORITY`]); false on a
    /// machine that does not grant SCHED_FIFO (or before the thread has started).
    pub fn realtime(&self) -> bool {
        self.shared.realtime.load(Ordering::SeqCst)
    }
    /// The servos' current time, s.
    pub fn now(&self) -> f64 {
        self.shared.clock.now()
    }
    /// Moves the servos' time forward by `d` (with either time source).
    pub fn advance(&self, d: Duration) {
        let ns = d.as_nanos().min(u64::MAX as u128) as u64;
        self.shared.clock.offset_ns.fetch_add(ns, Ordering::SeqCst);
    }
    /// Snapshot of servo `id` (None if there is none).
    pub fn servo(&self, id: u8) -> Option<ServoState> {
        let now = self.now();
        self.shared.bus().state(now, id)
    }
    /// Goal Position of servo `id`, ticks.
    pub fn goal_position(&self, id: u8) -> Option<i32> {
        self.servo(id).map(|s| s.goal_position)
    }
    /// Present Position of servo `id`, ticks.
    pub fn present_position(&self, id: u8) -> Option<i32> {
        self.servo(id).map(|s| s.present_position)
    }
    /// Torque Enable of servo `id`.
    pub fn torque_enabled(&self, id: u8) -> Option<bool> {
        self.servo(id).map(|s| s.torque_enabled)
    }
    /// Raw control-table bytes of servo `id`.
    pub fn read_table(&self, id: u8, address: u16, len: u16) -> Option<Vec<u8>> {
        let now = self.now();
        self.shared.bus().read_table(now, id, address, len)
    }
    /// Sets control-table bytes directly, bypassing access rules (test setup).
    pub fn write_table(&self, id: u8, address: u16, data: &[u8]) -> bool {
        let now = self.now();
        self.shared.bus().write_table(now, id, address, data)
    }
    /// Raises hardware error `bits` on servo `id` (see [`table::hardware_error`]); 0 clears.
    pub fn set_hardware_error(&self, id: u8, bits: u8) -> bool {
        let now = self.now();
        self.shared.bus().set_hardware_error(now, id, bits)
    }
    /// Makes servo `id` silent (no answer to anything, as with a broken return line; it
    /// still executes what it receives) or answering again.
    pub fn set_silent(&self, id: u8, silent: bool) -> bool {
        self.shared.bus().set_silent(id, silent)
    }
    /// Puts servo `id` at `ticks` at once.
    pub fn set_position(&self, id: u8, ticks: f64) -> bool {
        let now = self.now();
        self.shared.bus().set_position(now, id, ticks)
    }
    /// Counters of what the bus received.
    pub fn stats(&self) -> Stats {
        self.shared.bus().stats()
    }
    /// Waits until `cond` holds (checked every millisecond) or `timeout` has passed;
    /// returns whether it held. Instructions without a status packet (SYNC WRITE, BULK
    /// WRITE, broadcasts) return to the client before the bus has executed them: a test
    /// waits here before inspecting their effect, or before advancing a manual clock.
    pub fn wait_until(&self, timeout: Duration, mut cond: impl FnMut(&Self) -> bool) -> bool {
        let end = Instant::now() + timeout;
        loop {
            if cond(self) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    /// Waits until at least `n` instruction packets have arrived since spawn; whether
    /// they did within `timeout`.
    pub fn wait_for_packets(&self, n: u64, timeout: Duration) -> bool {
        self.wait_until(timeout, |e| e.stats().packets >= n)
    }
    /// Stops the bus and waits for its thread.
    pub fn stop(mut self) {
        self.shutdown();
    }
    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}
