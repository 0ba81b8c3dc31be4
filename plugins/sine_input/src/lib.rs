//! A sinusoidal operator as a Fulcrum input source plugin (kind `source`): the twist
//! `[v; ω] = sin(2π f (t − start)) · [linear; angular]`, sent at `rate` like a sampled
//! master, silent before `start` and after `stop`. What a study of tracking uses (a
//! frequency response of the teleop task under the constraints), and the worked example of
//! a source plugin: a scene selects it with `[input] source = "sine_input"` and
//! `parameters = { ... }`, and the runtime checks its commands as every source's.

use fulcrum_plugin_api::prelude::*;

/// a sinusoidal operator: sin(2π f (t − start)) times a twist, sent at a fixed rate
#[plugin(source, init = check)]
pub struct SineInput {
    /// amplitude of the linear velocity, in `frame`
    #[param(unit = "m/s", default = [0.0; 3])]
    linear: [f64; 3],
    /// amplitude of the angular velocity, in `frame`
    #[param(unit = "rad/s", default = [0.0; 3])]
    angular: [f64; 3],
    /// frequency of the sine
    #[param(unit = "1/s", default = 0.5, positive)]
    frequency: f64,
    /// how often a command is sent (a master's sampling rate)
    #[param(unit = "1/s", default = 50.0, positive)]
    rate: f64,
    /// first command, from the start of the run
    #[param(unit = "s", default = 0.0, min = 0.0)]
    start: f64,
    /// no command from this time on (a silence the runtime holds); infinite: never
    #[param(unit = "s", default = f64::INFINITY, positive)]
    stop: f64,
    /// the frame of the commands: world, tool or camera
    #[param(default = "world")]
    frame: String,
    /// the frame as the command carries it
    #[state]
    command_frame: Option<CommandFrame>,
    /// index of the next command to send
    #[state]
    next: u64,
}

impl SineInput {
    fn check(&mut self) -> Result<(), PluginError> {
        self.command_frame = Some(
            *CommandFrame::ALL
                .iter()
                .find(|c| c.name() == self.frame)
                .ok_or_else(|| {
                    PluginError::new(format!(
                        "`frame` = \"{}\": \"world\", \"tool\" or \"camera\"",
                        self.frame
                    ))
                })?,
        );
        if self.stop <= self.start {
            return Err(PluginError::new(format!(
                "`stop` = {} s is not after `start` = {} s",
                self.stop, self.start
            )));
        }
        Ok(())
    }
}

impl Source for SineInput {
    fn poll(&mut self, t: f64) -> Result<Option<OperatorCommand>, PluginError> {
        // Command k is due at start + k / rate (on the run's clock: deterministic in
        // lockstep); the latest due one is sent, the ones in between skipped.
        let due = |k: u64| self.start + k as f64 / self.rate;
        if t + 1e-9 < due(self.next) || t >= self.stop {
            return Ok(None);
        }
        while due(self.next + 1) <= t + 1e-9 {
            self.next += 1;
        }
        let at = due(self.next);
        self.next += 1;
        let s = (2.0 * std::f64::consts::PI * self.frequency * (at - self.start)).sin();
        let (l, w) = (self.linear, self.angular);
        Ok(Some(OperatorCommand {
            twist: [s * l[0], s * l[1], s * l[2], s * w[0], s * w[1], s * w[2]],
            frame: self.command_frame.unwrap_or(CommandFrame::World),
            clutch: false,
            deadman: true,
        }))
    }
}
