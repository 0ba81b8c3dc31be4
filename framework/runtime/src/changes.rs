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

/// A change applied (or refused) before a tick, and the value it replaced: until the tick
/// has shown its first step (see [`StepGuard`]) it may still be undone.
#[derive(Clone, Debug)]
pub(crate) struct Pending {
    pub event: ChangeEvent,
    /// The value in force before an applied change (scene syntax, SI).
    pub previous: Option<String>,
}

/// Applies every request due by `t` to `controller`, into `pending` (answered once the
/// tick has run: [`StepGuard`] may undo them).
pub(crate) fn apply_due(
    source: &mut dyn ChangeSource,
    controller: &mut Controller,
    tick: u64,
    t: f64,
    pending: &mut Vec<Pending>,
) {
    while let Some(request) = source.poll(t) {
        let previous = controller.parameter_text(&request.task, &request.parameter);
        let outcome = controller.set_parameter(&request.task, &request.parameter, &request.value);
        pending.push(Pending {
            event: ChangeEvent {
                tick,
                t,
                request,
                outcome,
            },
            previous,
        });
    }
}

/// The bound on the first step after a live change (issue 18 item 3: a change of a
/// suture's frame moved d1 by 16.6 mm in one tick). Each joint may move at most at its
/// `max_speed`; a joint without one at most at `linear` or `angular` (`[optimizer]
/// change_max_speed`, `change_max_angular_speed`), or twice the rate it had the tick
/// before, whichever is larger (a change during a fast motion is not a jump). A change
/// whose first tick steps past this is undone and the tick solved again without it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepGuard {
    /// For a linear joint without `max_speed`, m/s.
    pub linear: f64,
    /// For an angular joint without `max_speed`, rad/s.
    pub angular: f64,
}

impl Default for StepGuard {
    /// 20 mm/s and 20 deg/s: past what a surgical tool does in one tick by design.
    fn default() -> Self {
        StepGuard {
            linear: 0.02,
            angular: 20f64.to_radians(),
        }
    }
}

impl StepGuard {
    /// The first joint whose rate `sdot` steps past its bound (`before`: the rates of
    /// the tick before), said as a refusal.
    pub fn violation(
        &self,
        joints: &[fulcrum_core::Coord],
        sdot: &[f64],
        before: &[f64],
    ) -> Option<String> {
        for ((j, v), b) in joints.iter().zip(sdot).zip(before) {
            let (limit, whose) = if j.max_speed.is_finite() {
                (j.max_speed, "its max_speed")
            } else {
                let guard = match j.motion {
                    fulcrum_core::Motion::Linear => self.linear,
                    fulcrum_core::Motion::Angular => self.angular,
                };
                (
                    guard.max(2.0 * b.abs()),
                    "the live-change bound for a joint without max_speed",
                )
            };
            if v.abs() > limit * (1.0 + 1e-9) {
                let unit = j.motion.speed_unit();
                return Some(format!(
                    "its first tick would move joint `{}` at {:.6e} {unit}, over {:.6e} {unit} ({whose}): \
                     undone, the tick solved without it",
                    j.name,
                    v.abs(),
                    limit
                ));
            }
        }
        None
    }
}
