//! Fulcrum's runtime: the optimizer, servo and telemetry loops ([`runner`]), the clock
//! they share ([`clock`]: virtual for lockstep runs, wall for real time), the software
//! servo with its safety supervisor ([`servo`]) over one backend or a group of them
//! ([`group`]: one per arm), the operator's input with its checks
//! ([`operator`]), and statistics in fixed memory ([`stats`]). It drives a
//! [`fulcrum_core::Controller`], a [`fulcrum_core::BackendModel`] and optionally a
//! [`fulcrum_core::InputSource`]; it knows nothing of plugins or files.

pub mod changes;
pub mod clock;
pub mod group;
pub mod operator;
pub mod runner;
pub mod servo;
pub mod stats;

pub use changes::{ChangeEvent, ChangeRequest, ChangeSource, Schedule, StepGuard};
pub use clock::{Clock, LoopStats, VirtualClock, WallClock};
pub use group::{BackendGroup, Member};
pub use operator::{CommandBounds, InputCounts, Operator, MAX_TOOLS};
pub use runner::{
    run, Ended, Inputs, Mode, PlanBasis, Record, RunConfig, RunReport, Sink, ThreadPolicy,
    MAX_ACTIVE_TASKS, MAX_LEVELS, MAX_OUTPUTS, STOP_BY_OPERATOR,
};
pub use servo::{Fault, Gains, OperatingState, Segment, Servo, ServoConfig, MAX_DOF};
pub use stats::{Decimated, Histogram};
