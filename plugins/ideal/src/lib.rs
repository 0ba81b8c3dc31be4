//! `ideal`: the backend of Fulcrum's kinematic simulation, as ros2_control's mock
//! hardware is for its controllers. Every channel is a position drive that is exactly
//! where it was last commanded: a read returns the last position written (and the rate
//! of the last step), bit for bit. A scene without a `[backend]` table runs over it, with
//! the servo period equal to the optimizer period, so the joints follow the optimizer's
//! ṡ exactly on the virtual clock: `s ← s + ṡ ΔT`, the paper's kinematic simulation.
//!
//! What "ideal" leaves out is everything a real drive adds: the measurement is the
//! command of the previous servo cycle (a sampled servo reads before it writes), with no
//! dynamics, noise, delay beyond that cycle, or silence. It starts at the scene's start
//! state and is never hardware, so lockstep runs over it are deterministic.

use fulcrum_plugin_api::prelude::*;

/// The drives: the last command of each channel and the one before it.
#[derive(Default)]
pub struct Ideal {
    position: Vec<f64>,
    velocity: Vec<f64>,
    active: bool,
}

impl Plugin for Ideal {
    const NAME: &'static str = "ideal";
    const DESCRIPTION: &'static str =
        "ideal position drives: measured = last commanded, exactly (the kinematic simulation)";
    const PARAMS: &'static [ParamDecl] = &[];

    fn create(_params: &Params<'_>) -> Result<Self, PluginError> {
        Ok(Ideal::default())
    }
}

impl Backend for Ideal {
    fn configure(&mut self, chain: &ChainView<'_>) -> Result<BackendShape, PluginError> {
        let n = chain.dof();
        if n == 0 {
            return Err(PluginError::new("the chain has no joints to drive"));
        }
        self.position = (0..n).map(|i| chain.start(i)).collect();
        if let Some(i) = self.position.iter().position(|v| !v.is_finite()) {
            return Err(PluginError::new(format!(
                "start position of joint `{}` is not finite ({})",
                chain.joint(i).name,
                self.position[i]
            )));
        }
        self.velocity = vec![0.0; n];
        Ok(BackendShape {
            space: Space::Joint,
            command_mode: CommandMode::Position,
            channels: n,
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
        let n = self.position.len();
        if out.position.len() != n || out.velocity.len() != n {
            return Err(PluginError::new(format!(
                "ideal has {n} channels, the measurement buffers hold {} positions and {} velocities",
                out.position.len(),
                out.velocity.len()
            )));
        }
        out.position.copy_from_slice(&self.position);
        out.velocity.copy_from_slice(&self.velocity);
        out.stale = false;
        Ok(())
    }

    fn write(&mut self, _t: f64, dt: f64, command: &[f64]) -> Result<(), PluginError> {
        let n = self.position.len();
        if command.len() != n {
            return Err(PluginError::new(format!(
                "ideal has {n} channels, got {} commands",
                command.len()
            )));
        }
        if let Some(i) = command.iter().position(|v| !v.is_finite()) {
            return Err(PluginError::new(format!(
                "position command of channel {i} is not finite ({})",
                command[i]
            )));
        }
        // An inactive drive holds where it is.
        if !self.active {
            self.velocity.fill(0.0);
            return Ok(());
        }
        for ((p, v), c) in self
            .position
            .iter_mut()
            .zip(&mut self.velocity)
            .zip(command)
        {
            *v = if dt > 0.0 { (c - *p) / dt } else { 0.0 };
            *p = *c;
        }
        Ok(())
    }
}

export_plugin!(backend Ideal);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_inactive_drive_holds_and_an_active_one_is_where_it_was_told() {
        let mut b = Ideal {
            position: vec![0.1, 0.2],
            velocity: vec![0.0; 2],
            active: false,
        };
        b.write(0.0, 0.01, &[1.0, 1.0]).unwrap();
        assert_eq!(b.position, vec![0.1, 0.2]);
        b.activate().unwrap();
        b.write(0.0, 0.01, &[0.3, 0.2]).unwrap();
        assert_eq!(b.position, vec![0.3, 0.2]);
        assert!((b.velocity[0] - 20.0).abs() < 1e-9 && b.velocity[1] == 0.0);
        let err = b.write(0.0, 0.01, &[f64::NAN, 0.0]).unwrap_err();
        assert!(err.to_string().contains("channel 0"), "{err}");
        assert_eq!(
            b.position,
            vec![0.3, 0.2],
            "a refused command changes nothing"
        );
    }
}
