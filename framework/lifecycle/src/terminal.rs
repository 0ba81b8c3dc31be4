//! Where a run's words go. A run's report goes to a stdout that may be a closed pipe
//! (`fulcrum run … | head`) or a terminal that hung up (SIGHUP), and a failed print must
//! not end a run that is still stopping its motors: [`Stdio`] and the macros never panic.
//! Python keeps the lines instead ([`Collected`]).

/// A run's two streams: the report (stdout) and the notes, warnings and errors (stderr).
pub trait Terminal {
    /// A line of the report.
    fn out(&mut self, line: &str);
    /// A note, warning or error.
    fn err(&mut self, line: &str);
}

/// The process's stdout and stderr, never panicking.
pub struct Stdio;

impl Terminal for Stdio {
    fn out(&mut self, line: &str) {
        crate::outln!("{line}");
    }
    fn err(&mut self, line: &str) {
        crate::errln!("{line}");
    }
}

/// Lines kept, for a front end that shows them its own way (Python).
#[derive(Default, Debug, Clone)]
pub struct Collected {
    /// The report's lines.
    pub out: Vec<String>,
    /// The notes, warnings and errors.
    pub err: Vec<String>,
}

impl Terminal for Collected {
    fn out(&mut self, line: &str) {
        self.out.push(line.to_string());
    }
    fn err(&mut self, line: &str) {
        self.err.push(line.to_string());
    }
}

/// `println!` that never panics (see the module's documentation); the error is dropped:
/// nothing is left to tell it to.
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
