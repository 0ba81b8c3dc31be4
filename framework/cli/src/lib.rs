//! The `fulcrum` command's keyboard console as a library: [`teleop::Keyboard`] is the
//! front end `fulcrum teleop` joins to a run (through `fulcrum-lifecycle`, which owns the
//! run's lifecycle for every front end): the keys as the operator, a terminal screen, a
//! prompt for live changes.

pub mod teleop;
