//! Several backends as one: a scene with one `[[backend]]` per arm (simulated motors on
//! one, Dynamixel servos on the other, the ideal backend for the joints no table names)
//! runs one servo and one supervisor over all of them. The group is what that servo
//! drives: it scatters each cycle's command to the backends and gathers their readings,
//! so that a fault on any one of them is a fault of the run, and the stop that follows
//! commands zero motion to every backend and deactivates every one of them (a backend
//! that fails to deactivate does not keep the others' torque on).
//!
//! A read reads every backend even after one failed (the others' positions are then the
//! ones the FAULT holds); the reading is fresh only when every backend's is. Messages name
//! the backend at fault: [`BackendModel::name`] of the group is the name of the backend
//! its last read or write found silent or failing, and the group's name otherwise.

use fulcrum_core::{BackendModel, BackendShape, CommandMode, ModelError, Space};

use crate::servo::MAX_DOF;

/// One backend of a group and the state indices of its joints.
pub struct Member {
    /// The backend.
    pub backend: Box<dyn BackendModel>,
    /// Its channels' joints, indices into the state, in channel order.
    pub joints: Vec<usize>,
}

/// A group of backends driving disjoint sets of joints, as one backend.
pub struct BackendGroup {
    members: Vec<Member>,
    name: String,
    /// The member the last read or write found silent or failing.
    culprit: Option<usize>,
    channels: usize,
    /// Scratch, one member at a time: fixed size, so the loop does not allocate.
    pos: [f64; MAX_DOF],
    vel: [f64; MAX_DOF],
    cmd: [f64; MAX_DOF],
}

impl BackendGroup {
    /// Groups `members`, whose joints must together be `0..n` exactly once each, every
    /// member in joint space with one channel per joint it names.
    pub fn new(members: Vec<Member>) -> Result<Self, String> {
        let n: usize = members.iter().map(|m| m.joints.len()).sum();
        if n > MAX_DOF {
            return Err(format!("{n} joints, the servo holds at most {MAX_DOF}"));
        }
        let mut seen = vec![false; n];
        for m in &members {
            let shape = m.backend.shape();
            if shape.channels != m.joints.len() {
                return Err(format!(
                    "backend `{}` has {} channels for its {} joints",
                    m.backend.name(),
                    shape.channels,
                    m.joints.len()
                ));
            }
            if shape.space != Space::Joint {
                return Err(format!(
                    "backend `{}` works in actuator space; a group of backends needs \
                     joint-space channels",
                    m.backend.name()
                ));
            }
            for &j in &m.joints {
                if j >= n || std::mem::replace(&mut seen[j], true) {
                    return Err(format!(
                        "backend `{}`: joint {j} is not one of the {n} joints, or is \
                         another backend's",
                        m.backend.name()
                    ));
                }
            }
        }
        let name = members
            .iter()
            .map(|m| m.backend.name())
            .collect::<Vec<_>>()
            .join("+");
        Ok(BackendGroup {
            members,
            name,
            culprit: None,
            channels: n,
            pos: [0.0; MAX_DOF],
            vel: [0.0; MAX_DOF],
            cmd: [0.0; MAX_DOF],
        })
    }

    /// The members, in scene order.
    pub fn members(&self) -> &[Member] {
        &self.members
    }

    /// The first error of `results`, named by its member (and remembered as the culprit).
    fn first_error(
        &mut self,
        k: usize,
        result: Result<(), ModelError>,
        first: &mut Option<ModelError>,
    ) {
        if let Err(e) = result {
            if first.is_none() {
                self.culprit = Some(k);
                *first = Some(e);
            }
        }
    }
}

impl BackendModel for BackendGroup {
    fn name(&self) -> &str {
        match self.culprit {
            Some(k) => self.members[k].backend.name(),
            None => &self.name,
        }
    }

    fn shape(&self) -> BackendShape {
        let first = self.members.first().map(|m| m.backend.shape());
        BackendShape {
            space: Space::Joint,
            command_mode: first.map_or(CommandMode::Position, |s| s.command_mode),
            channels: self.channels,
            hardware: self.members.iter().any(|m| m.backend.shape().hardware),
        }
    }

    fn channel_mode(&self, channel: usize) -> CommandMode {
        for m in &self.members {
            if let Some(c) = m.joints.iter().position(|&j| j == channel) {
                return m.backend.channel_mode(c);
            }
        }
        CommandMode::Position
    }

    /// Activates every member in order; when one fails, those already active are
    /// deactivated again (nothing is left holding torque for a run that does not start).
    fn activate(&mut self) -> Result<(), ModelError> {
        for k in 0..self.members.len() {
            if let Err(e) = self.members[k].backend.activate() {
                self.culprit = Some(k);
                for m in self.members[..k].iter_mut().rev() {
                    let _ = m.backend.deactivate();
                }
                return Err(e);
            }
        }
        self.culprit = None;
        Ok(())
    }

    /// Deactivates every member, whatever the others do. On a failure the error says
    /// each member's outcome (`left`: the failure; `right`: deactivated), so that a
    /// report tells which drives may still hold torque and which are off.
    fn deactivate(&mut self) -> Result<(), ModelError> {
        let mut first = None;
        let mut outcomes = Vec::with_capacity(self.members.len());
        for k in 0..self.members.len() {
            let r = self.members[k].backend.deactivate();
            let name = self.members[k].backend.name();
            outcomes.push(match &r {
                Ok(()) => format!("`{name}`: deactivated"),
                Err(e) => format!("`{name}`: {e}"),
            });
            self.first_error(k, r, &mut first);
        }
        match first {
            None => Ok(()),
            Some(e) => Err(ModelError {
                call: e.call,
                message: outcomes.join("; "),
                panicked: e.panicked,
            }),
        }
    }

    fn read(
        &mut self,
        t: f64,
        dt: f64,
        position: &mut [f64],
        velocity: &mut [f64],
    ) -> Result<bool, ModelError> {
        let mut first = None;
        let mut fresh = true;
        let mut stale = None;
        for k in 0..self.members.len() {
            let c = self.members[k].joints.len();
            let r = self.members[k]
                .backend
                .read(t, dt, &mut self.pos[..c], &mut self.vel[..c]);
            match r {
                Ok(f) => {
                    let m = &self.members[k];
                    for (i, &j) in m.joints.iter().enumerate() {
                        position[j] = self.pos[i];
                        velocity[j] = self.vel[i];
                    }
                    if !f && stale.is_none() {
                        stale = Some(k);
                    }
                    fresh &= f;
                }
                Err(e) => self.first_error(k, Err(e), &mut first),
            }
        }
        if let Some(e) = first {
            return Err(e);
        }
        self.culprit = stale;
        Ok(fresh)
    }

    /// Writes every member its channels' commands, even after one failed (the others
    /// then still get the zero motion of a stop); the first failure is returned.
    fn write(&mut self, t: f64, dt: f64, command: &[f64]) -> Result<(), ModelError> {
        let mut first = None;
        for k in 0..self.members.len() {
            let c = self.members[k].joints.len();
            for (i, &j) in self.members[k].joints.iter().enumerate() {
                self.cmd[i] = command[j];
            }
            let r = self.members[k].backend.write(t, dt, &self.cmd[..c]);
            self.first_error(k, r, &mut first);
        }
        first.map_or(Ok(()), Err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// What a fake backend saw and does.
    #[derive(Default)]
    struct Log {
        active: bool,
        written: Vec<f64>,
        fail_read: bool,
        fail_deactivate: bool,
        stale: bool,
        deactivations: u32,
    }

    fn err(call: &'static str, message: &str) -> ModelError {
        ModelError {
            call,
            message: message.into(),
            panicked: false,
        }
    }

    struct Fake {
        name: String,
        mode: CommandMode,
        at: Vec<f64>,
        log: Arc<Mutex<Log>>,
    }

    impl BackendModel for Fake {
        fn name(&self) -> &str {
            &self.name
        }
        fn shape(&self) -> BackendShape {
            BackendShape {
                space: Space::Joint,
                command_mode: self.mode,
                channels: self.at.len(),
                hardware: false,
            }
        }
        fn activate(&mut self) -> Result<(), ModelError> {
            self.log.lock().unwrap().active = true;
            Ok(())
        }
        fn deactivate(&mut self) -> Result<(), ModelError> {
            let mut l = self.log.lock().unwrap();
            l.deactivations += 1;
            l.active = false;
            if l.fail_deactivate {
                return Err(err("deactivate", "bus gone"));
            }
            Ok(())
        }
        fn read(
            &mut self,
            _t: f64,
            _dt: f64,
            position: &mut [f64],
            velocity: &mut [f64],
        ) -> Result<bool, ModelError> {
            let l = self.log.lock().unwrap();
            if l.fail_read {
                return Err(err("read", "unplugged"));
            }
            position.copy_from_slice(&self.at);
            velocity.fill(0.0);
            Ok(!l.stale)
        }
        fn write(&mut self, _t: f64, _dt: f64, command: &[f64]) -> Result<(), ModelError> {
            self.log.lock().unwrap().written = command.to_vec();
            Ok(())
        }
    }

    fn fake(name: &str, mode: CommandMode, at: &[f64]) -> (Box<dyn BackendModel>, Arc<Mutex<Log>>) {
        let log = Arc::new(Mutex::new(Log::default()));
        let b = Fake {
            name: name.into(),
            mode,
            at: at.to_vec(),
            log: log.clone(),
        };
        (Box::new(b), log)
    }

    fn two() -> (BackendGroup, Arc<Mutex<Log>>, Arc<Mutex<Log>>) {
        let (l, ll) = fake("left", CommandMode::Effort, &[1.0, 2.0]);
        let (r, rl) = fake("right", CommandMode::Position, &[3.0]);
        let g = BackendGroup::new(vec![
            Member {
                backend: l,
                joints: vec![0, 2],
            },
            Member {
                backend: r,
                joints: vec![1],
            },
        ])
        .unwrap();
        (g, ll, rl)
    }

    #[test]
    fn readings_and_commands_go_to_their_joints() {
        let (mut g, ll, rl) = two();
        assert_eq!(g.name(), "left+right");
        assert_eq!(g.shape().channels, 3);
        assert_eq!(g.channel_mode(0), CommandMode::Effort);
        assert_eq!(g.channel_mode(1), CommandMode::Position);
        assert_eq!(g.channel_mode(2), CommandMode::Effort);
        let (mut p, mut v) = ([0.0; 3], [9.0; 3]);
        assert!(g.read(0.0, 1e-3, &mut p, &mut v).unwrap());
        assert_eq!(p, [1.0, 3.0, 2.0]);
        assert_eq!(v, [0.0; 3]);
        g.write(0.0, 1e-3, &[10.0, 30.0, 20.0]).unwrap();
        assert_eq!(ll.lock().unwrap().written, vec![10.0, 20.0]);
        assert_eq!(rl.lock().unwrap().written, vec![30.0]);
    }

    #[test]
    fn one_stale_member_makes_the_reading_stale_and_is_named() {
        let (mut g, _ll, rl) = two();
        rl.lock().unwrap().stale = true;
        let (mut p, mut v) = ([0.0; 3], [0.0; 3]);
        assert!(!g.read(0.0, 1e-3, &mut p, &mut v).unwrap());
        assert_eq!(g.name(), "right");
        rl.lock().unwrap().stale = false;
        assert!(g.read(0.0, 1e-3, &mut p, &mut v).unwrap());
        assert_eq!(g.name(), "left+right");
    }

    #[test]
    fn a_failing_member_is_named_and_the_others_still_read_and_stop() {
        let (mut g, ll, rl) = two();
        g.activate().unwrap();
        ll.lock().unwrap().fail_read = true;
        let (mut p, mut v) = ([0.0; 3], [0.0; 3]);
        let e = g.read(0.0, 1e-3, &mut p, &mut v).unwrap_err();
        assert!(e.to_string().contains("unplugged"), "{e}");
        assert_eq!(g.name(), "left");
        // The other member was read all the same.
        assert_eq!(p[1], 3.0);
        // A failed deactivation of one does not keep the other's torque on.
        ll.lock().unwrap().fail_deactivate = true;
        let e = g.deactivate().unwrap_err();
        assert!(
            e.message.contains("`left`: `deactivate` failed: bus gone"),
            "{e}"
        );
        assert!(e.message.contains("`right`: deactivated"), "{e}");
        assert!(!rl.lock().unwrap().active);
        assert_eq!(rl.lock().unwrap().deactivations, 1);
    }

    #[test]
    fn joints_must_be_covered_once() {
        let (l, _) = fake("left", CommandMode::Effort, &[1.0]);
        let (r, _) = fake("right", CommandMode::Effort, &[1.0]);
        let e = BackendGroup::new(vec![
            Member {
                backend: l,
                joints: vec![0],
            },
            Member {
                backend: r,
                joints: vec![0],
            },
        ]);
        assert!(e.is_err());
        let (l, _) = fake("left", CommandMode::Effort, &[1.0, 2.0]);
        assert!(BackendGroup::new(vec![Member {
            backend: l,
            joints: vec![0],
        }])
        .is_err());
    }
}
