//! Issue 23: random hierarchies (2-4 levels, rank-deficient and infeasible levels,
//! inequality tasks and bounds at every level) through the controller with the dense solver
//! and with clarabel, against the independent lexicographic reference of
//! `fulcrum_tests::hierarchy`: the dense solver within its bounds on every level and every
//! feasibility verdict as the reference's; clarabel's cascade as measured (below).
//!
//! `FULCRUM_HIERARCHIES=N` sets the count (default 2000 for the test suite; the figures in
//! docs/dense-qp.md are of 10,000 in release, as `--hierarchies 10000` of the differential
//! bench prints them).

use fulcrum_tests::hierarchy;

#[test]
fn random_hierarchies_match_the_lexicographic_reference() {
    let count: u64 = std::env::var("FULCRUM_HIERARCHIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let tally = hierarchy::run(1..=count);
    print!("{}", tally.report());
    // The generator must produce what the test claims to cover.
    assert!(
        tally.infeasible > 0 && tally.rank_deficient_levels > 0,
        "{tally:?}"
    );
    assert!(
        tally.dense.disagreements.is_empty(),
        "dense: {} disagreements",
        tally.dense.disagreements.len()
    );
    assert_eq!(
        tally.dense.lower_level_failures, 0,
        "dense: a lower level failed"
    );
    // clarabel's cascade never claims a point where there is none. A level's optimum held
    // as an equality at an interior-point answer meets that level's active inequalities
    // only to 10⁻⁸, and the next level's set is then empty or a sliver: that level fails,
    // and the tick is solved with the answer of the level above (`keep_above`, the
    // default), which meets the reference on every level it is for; with `hold` exactly
    // those ticks fail. Beyond that, clarabel leaves a few hierarchies unsolved at level 0
    // or solves a lower level off beyond 10⁻⁵: measured 8 of 10,000 (docs/dense-qp.md,
    // "Priority levels"), held here at 0.2 %.
    let c = &tally.clarabel;
    assert_eq!(
        c.solved_infeasible, 0,
        "clarabel solved an infeasible hierarchy"
    );
    assert!(
        c.lower_level_failures > 0,
        "the family no longer makes a lower level fail"
    );
    assert_eq!(
        c.unsolved_holding, c.lower_level_failures,
        "clarabel: the ticks `hold` fails are the ticks `keep_above` solved past a lower level"
    );
    assert!(
        (c.unsolved + c.off) * 500 <= tally.hierarchies,
        "clarabel: {} unsolved and {} off of {} hierarchies, beyond 0.2 %",
        c.unsolved,
        c.off,
        tally.hierarchies
    );
}
