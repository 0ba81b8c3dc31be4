//! The engine's floor: robot models as the core sees them ([`model`]), generic serial
//! composition of robots into one chain with world-frame poses and Jacobians of every
//! frame ([`chain`]) and their check against finite differences ([`jacobian_check`]), the QP as solvers see it and the solver trait ([`qp`]), QP
//! instance files for replay ([`qpfile`]), and a singular value decomposition that
//! holds where nalgebra's does not ([`svd`]).
//!
//! The value types it shares with plugins (`Coord`, `Motion`, `TaskShape`,
//! `BackendShape`, ...) are `fulcrum-types`', re-exported here.
//!
//! It knows nothing of plugins, files or threads: the host turns plugins into
//! [`model::RobotModel`]s, the runtime schedules the ticks.

pub mod backend;
pub mod blocking;
pub mod chain;
pub mod controller;
pub mod dense;
pub mod held;
pub mod input;
pub mod jacobian_check;
pub mod model;
pub mod polish;
pub mod qp;
pub mod qpfile;
pub mod svd;
pub mod task;

pub use backend::BackendModel;
pub use chain::{Chain, ChainError, FrameInfo, Link};
pub use controller::{
    Controller, ControllerConfig, ControllerError, FallbackUse, LevelReport, LowerLevelFailure,
    TaskSlot, TickOutcome,
};
pub use fulcrum_types::{
    BackendShape, CommandFrame, CommandMode, Coord, Dimension, InputState, Motion, OperatorCommand,
    OperatorInput, Space, TaskShape, MAX_INPUT_TOOLS,
};
pub use input::InputSource;
pub use model::{ModelError, RobotEval, RobotModel};
pub use qp::{Qp, SolveInfo, SolveStatus, Solver};
pub use task::{TaskModel, TaskRows, TickData};
