//! The `fulcrum` command's run front end as a library: [`run::run`] turns a scene file and
//! the command line's options into a run (through `fulcrum-launch`, `fulcrum-runtime` and
//! `fulcrum-report`) and prints its report. Other front ends reuse it: `fulcrum teleop`
//! (the keyboard, [`teleop`]) and `fulcrum-zenoh` (a console over the network), which
//! joins a run through [`run::Remote`] without this crate depending on Zenoh.

pub mod run;
pub mod signals;
pub mod teleop;

/// `println!` that never panics: a run's report goes to a stdout that may be a closed pipe
/// (`fulcrum run … | head`) or a terminal that hung up (SIGHUP), and a failed print must
/// not end a run that is still stopping its motors. The error is dropped: nothing is left
/// to tell it to.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stdout(), $($arg)*);
    }};
}

/// `eprintln!` that never panics (see [`outln!`]).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}
