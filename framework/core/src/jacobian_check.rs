//! The chain's frames against finite differences (`fulcrum kinematics --check`): the
//! algorithm is `fulcrum_types::jacobian_check`'s (see it for the step and the error's
//! definition); here the chain is its kinematics, every frame asked for, poses and
//! Jacobians in the world frame.

pub use fulcrum_types::jacobian_check::{FrameCheck, STEP};

use crate::chain::{Chain, ChainError};
use fulcrum_types::jacobian_check::{self as fd, Kinematics};

struct ChainKinematics<'a>(&'a mut Chain);

impl Kinematics for ChainKinematics<'_> {
    fn frames(&self) -> usize {
        self.0.frames().len()
    }
    fn evaluate(&mut self, q: &[f64]) -> Result<(), String> {
        self.0.evaluate(q).map_err(|e| e.to_string())
    }
    fn pose(&self, f: usize) -> [f64; 16] {
        let m = self.0.pose(f).to_homogeneous();
        let mut out = [0.0; 16];
        out.copy_from_slice(m.as_slice());
        out
    }
    fn jacobian(&self, f: usize, r: usize, c: usize) -> f64 {
        self.0.jacobian(f)[(r, c)]
    }
}

/// Checks every frame of `chain` (all asked for) at each state, in the chain's frame
/// order. The chain is left evaluated at the first state.
pub fn check_jacobians(
    chain: &mut Chain,
    states: &[Vec<f64>],
) -> Result<Vec<FrameCheck>, ChainError> {
    chain.ask_all_frames();
    // A state the chain refuses is reported as the chain's own error.
    if let Some(q) = states.iter().find(|q| q.len() != chain.dof()) {
        return Err(ChainError::StateLength {
            expected: chain.dof(),
            found: q.len(),
        });
    }
    for q in states {
        chain.evaluate(q)?;
    }
    fd::check(&mut ChainKinematics(chain), states).map_err(|message| ChainError::Robot {
        robot: "?".into(),
        error: crate::model::ModelError {
            call: "evaluate",
            message,
            panicked: false,
        },
    })
}

/// `count` states within the chain's (effective) limits, from `seed`.
pub fn random_states(chain: &Chain, count: usize, seed: u64) -> Vec<Vec<f64>> {
    fd::random_states(chain.joints(), count, seed)
}
