//! A gamepad as the operator's master, an input source plugin (kind `source`) over the
//! Linux joystick interface (`/dev/input/jsN`, `linux/joystick.h`): 8-byte events
//! `{u32 time_ms, i16 value, u8 type, u8 number}`, type 1 a button, 2 an axis, 0x80 the
//! initial state. No system library and no dependency beyond libc, where gilrs would bring
//! libudev (docs/teleop.md "gamepad"); and the protocol can be emulated by writing events
//! into a FIFO, which is how the tests drive it.
//!
//! Mapping (an Xbox-style pad as the kernel numbers it; every index is a parameter):
//! left stick x → vx, left stick y → −vy (up is +y), right stick y → −vz, right stick x →
//! −ωz, each past a dead zone and scaled to `speed` / `angular_speed` at full deflection;
//! the deadman (default LB) must be held, the clutch (default RB) held opens it. `poll`
//! drains the pending events without blocking and sends the pad's state every tick, so a
//! connected pad is never silent; a pad unplugged (the device gone, or the FIFO's writer
//! closed) sends nothing more, and the runtime's time-out holds the gripper.

use std::fs::File;
use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;

use fulcrum_plugin_api::prelude::*;

/// Axis values are −32767..32767.
const FULL: f64 = 32767.0;

/// a gamepad (Linux joystick interface) as the operator's master
#[plugin(source, init = open)]
pub struct Gamepad {
    /// the joystick device (or a FIFO that speaks its protocol)
    #[param(default = "/dev/input/js0")]
    device: String,
    /// linear speed at full deflection, world frame
    #[param(unit = "m/s", default = 0.002, positive)]
    speed: f64,
    /// angular speed at full deflection
    #[param(unit = "rad/s", default = 0.08726646259971647, positive)]
    angular_speed: f64,
    /// fraction of the travel around the centre that counts as zero
    #[param(default = 0.1, min = 0.0, max = 0.9)]
    deadzone: f64,
    /// axis driving vx (−1: none)
    #[param(default = 0, min = -1, max = 31)]
    axis_vx: i64,
    /// axis driving vy, inverted (−1: none)
    #[param(default = 1, min = -1, max = 31)]
    axis_vy: i64,
    /// axis driving vz, inverted (−1: none)
    #[param(default = 4, min = -1, max = 31)]
    axis_vz: i64,
    /// axis driving ωz, inverted (−1: none)
    #[param(default = 3, min = -1, max = 31)]
    axis_wz: i64,
    /// the deadman button, held to move (−1: none, always held)
    #[param(default = 4, min = -1, max = 31)]
    deadman_button: i64,
    /// the clutch button, held to open the clutch (−1: none)
    #[param(default = 5, min = -1, max = 31)]
    clutch_button: i64,
    /// the open device
    #[state]
    file: Option<File>,
    /// the pad's state: 32 axes, 32 buttons
    #[state]
    axes: Vec<i16>,
    #[state]
    buttons: Vec<bool>,
    /// the device is gone (EOF or an error)
    #[state]
    gone: bool,
    /// bytes of an event cut by a read
    #[state]
    partial: Vec<u8>,
}

impl Gamepad {
    fn open(&mut self) -> Result<(), PluginError> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&self.device)
            .map_err(|e| {
                PluginError::new(format!(
                    "cannot open the gamepad `{}`: {e} (is one connected? `device` names it, e.g. \"/dev/input/js0\")",
                    self.device
                ))
            })?;
        self.file = Some(file);
        self.axes = vec![0; 32];
        self.buttons = vec![false; 32];
        self.gone = false;
        self.partial.clear();
        Ok(())
    }

    /// Applies one event.
    fn event(&mut self, e: &[u8]) {
        let value = i16::from_le_bytes([e[4], e[5]]);
        let (kind, number) = (e[6] & !0x80, e[7] as usize);
        match kind {
            1 if number < self.buttons.len() => self.buttons[number] = value != 0,
            2 if number < self.axes.len() => self.axes[number] = value,
            _ => {}
        }
    }

    /// An axis in −1..1 past the dead zone (rescaled so it starts from 0 there).
    fn axis(&self, index: i64) -> f64 {
        let Some(&raw) = usize::try_from(index).ok().and_then(|i| self.axes.get(i)) else {
            return 0.0;
        };
        let a = (f64::from(raw) / FULL).clamp(-1.0, 1.0);
        if a.abs() <= self.deadzone {
            0.0
        } else {
            a.signum() * (a.abs() - self.deadzone) / (1.0 - self.deadzone)
        }
    }

    fn button(&self, index: i64, none: bool) -> bool {
        match usize::try_from(index)
            .ok()
            .and_then(|i| self.buttons.get(i))
        {
            Some(&b) => b,
            None => none,
        }
    }

    /// The command of the pad's current state.
    pub fn command(&self) -> OperatorCommand {
        let (v, w) = (self.speed, self.angular_speed);
        OperatorCommand {
            twist: [
                v * self.axis(self.axis_vx),
                -v * self.axis(self.axis_vy),
                -v * self.axis(self.axis_vz),
                0.0,
                0.0,
                -w * self.axis(self.axis_wz),
            ],
            frame: CommandFrame::World,
            clutch: self.button(self.clutch_button, false),
            deadman: self.button(self.deadman_button, true),
        }
    }
}

impl Source for Gamepad {
    fn poll(&mut self, _t: f64) -> Result<Option<OperatorCommand>, PluginError> {
        if self.gone {
            return Ok(None);
        }
        let mut buf = [0u8; 512];
        loop {
            let Some(f) = self.file.as_mut() else {
                return Ok(None);
            };
            match f.read(&mut buf) {
                // EOF: a FIFO whose writer closed; a real device reports an error instead.
                Ok(0) => {
                    self.gone = true;
                    return Ok(None);
                }
                Ok(n) => {
                    let mut bytes = std::mem::take(&mut self.partial);
                    bytes.extend_from_slice(&buf[..n]);
                    let whole = bytes.len() / 8 * 8;
                    for e in bytes[..whole].chunks_exact(8) {
                        self.event(e);
                    }
                    self.partial = bytes[whole..].to_vec();
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // Unplugged (ENODEV) or any other failure: silence, which the runtime holds.
                Err(_) => {
                    self.gone = true;
                    return Ok(None);
                }
            }
        }
        Ok(Some(self.command()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pad() -> Gamepad {
        Gamepad {
            device: String::new(),
            speed: 0.002,
            angular_speed: 0.1,
            deadzone: 0.1,
            axis_vx: 0,
            axis_vy: 1,
            axis_vz: 4,
            axis_wz: 3,
            deadman_button: 4,
            clutch_button: 5,
            file: None,
            axes: vec![0; 32],
            buttons: vec![false; 32],
            gone: false,
            partial: Vec::new(),
        }
    }

    fn ev(value: i16, kind: u8, number: u8) -> [u8; 8] {
        let v = value.to_le_bytes();
        [0, 0, 0, 0, v[0], v[1], kind, number]
    }

    #[test]
    fn sticks_and_buttons_map_to_the_twist_the_clutch_and_the_deadman() {
        let mut p = pad();
        assert!(!p.command().deadman, "the deadman starts released");
        p.event(&ev(1, 0x81, 4)); // initial state: LB held
        p.event(&ev(32767, 2, 0)); // full right
        p.event(&ev(-32767, 2, 1)); // full up
        p.event(&ev(3000, 2, 3)); // inside the dead zone
        let c = p.command();
        assert!((c.twist[0] - 0.002).abs() < 1e-15 && (c.twist[1] - 0.002).abs() < 1e-15);
        assert_eq!(c.twist[5], 0.0, "the dead zone");
        assert!(c.deadman && !c.clutch);
        p.event(&ev(16384, 2, 0)); // half: (0.5 − 0.1)/0.9 of full
        assert!((p.command().twist[0] - 0.002 * (16384.0 / FULL - 0.1) / 0.9).abs() < 1e-15);
        p.event(&ev(1, 1, 5));
        assert!(p.command().clutch);
        p.event(&ev(0, 1, 4));
        assert!(!p.command().deadman);
    }
}
