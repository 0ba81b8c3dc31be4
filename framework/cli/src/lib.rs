//! The `fulcrum` command's run front end as a library: [`run::run`] turns a scene file and
//! the command line's options into a run (through `fulcrum-launch`, `fulcrum-runtime` and
//! `fulcrum-report`) and prints its report. Other front ends reuse it: `fulcrum teleop`
//! (the keyboard, [`teleop`]) and `fulcrum-zenoh` (a console over the network), which
//! joins a run through [`run::Remote`] without this crate depending on Zenoh.

pub mod run;
pub mod signals;
pub mod teleop;
