//! Live parameter changes (reliability row 19): asked for by a console, a terminal UI or
//! a scene's schedule, applied by the optimizer loop between two ticks (the controller
//! validates each by the scene's rules and applies it whole or not at all), logged with
//! the tick at which it took effect, and answered.

use fulcrum_core::Controller;

/// A change asked for: `value` in the scene's syntax (a TOML value, e.g. `"2e-4 mm"`).
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeRequest {
    /// The task's instance name.
    pub task: String,
    /// The parameter.
    pub parameter: String,
    /// The new value, as a TOML value.
    pub value: String,
}

/// What became of a change.
#[derive(Clone, Debug, PartialEq)]
pub struct ChangeEvent {
    /// The first tick that runs with it (or the tick at which it was refused).
    pub tick: u64,
    /// That tick's time, s.
    pub t: f64,
    /// The request.
    pub request: ChangeRequest,
    /// The value as applied (SI), or why it was refused (nothing changed).
    pub outcome: Result<String, String>,
}

/// Where change requests come from. Polled by the optimizer loop before each tick; must
/// not block.
pub trait ChangeSource: Send {
    /// The next request due by run time `t`, if any.
    fn poll(&mut self, t: f64) -> Option<ChangeRequest>;
    /// Told what became of each request (a console answers on its `events` topic).
    fn answer(&mut self, event: &ChangeEvent) {
        let _ = event;
    }
}

/// A scene's schedule of changes (`[[change]]`), on the run's clock; a change with a
/// period repeats at `at + k·every`.
#[derive(Clone, Debug, Default)]
pub struct Schedule {
    /// (next time due, period, request), in no order.
    items: Vec<(f64, Option<f64>, ChangeRequest)>,
}

impl Schedule {
    /// Changes at their times (s), once each.
    pub fn new(items: Vec<(f64, ChangeRequest)>) -> Self {
        Schedule::repeating(items.into_iter().map(|(at, r)| (at, None, r)).collect())
    }

    /// Changes at their times (s), each repeated with its period (s) when it has one.
    pub fn repeating(items: Vec<(f64, Option<f64>, ChangeRequest)>) -> Self {
        Schedule { items }
    }
}

impl ChangeSource for Schedule {
    fn poll(&mut self, t: f64) -> Option<ChangeRequest> {
        // A tick's time is k·ΔT in floating point: a change at that instant is due at
        // that tick even when the product lands a few ulps below it. Due changes come
        // earliest first (ties in scene order).
        let mut first: Option<usize> = None;
        for (i, (at, _, _)) in self.items.iter().enumerate() {
            if *at <= t + 1e-9 && first.is_none_or(|f| *at < self.items[f].0) {
                first = Some(i);
            }
        }
        let i = first?;
        let (at, every, req) = &mut self.items[i];
        let req = req.clone();
        match every {
            // From the nominal time, not from t: no drift over an hour of repeats.
            Some(p) => *at += *p,
            None => {
                self.items.remove(i);
            }
        }
        Some(req)
    }
}

/// Applies every request due by `t` to `controller`; returns the events.
pub(crate) fn apply_due(
    source: &mut dyn ChangeSource,
    controller: &mut Controller,
    tick: u64,
    t: f64,
    events: &mut Vec<ChangeEvent>,
) {
    while let Some(request) = source.poll(t) {
        let outcome = controller.set_parameter(&request.task, &request.parameter, &request.value);
        let event = ChangeEvent {
            tick,
            t,
            request,
            outcome,
        };
        source.answer(&event);
        events.push(event);
    }
}
