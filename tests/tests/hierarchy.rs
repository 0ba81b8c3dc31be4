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
    // clarabel's cascade never claims a point where there is none. It leaves some
    // feasible hierarchies unsolved (a level's optimum held as an equality at an
    // interior-point answer meets its active inequalities only to 10⁻⁸, and the next
    // level's set is then empty or nearly so) and solves a few off: a known limitation
    // (docs/dense-qp.md, "Priority levels"), measured at 0.87 % of 10,000 hierarchies
    // (80 unsolved, 7 off beyond 10⁻⁵) and held here at 1 %.
    let c = &tally.clarabel;
    assert_eq!(
        c.solved_infeasible, 0,
        "clarabel solved an infeasible hierarchy"
    );
    assert!(
        (c.unsolved + c.off) * 100 <= tally.hierarchies,
        "clarabel: {} unsolved and {} off of {} hierarchies, beyond 1 %",
        c.unsolved,
        c.off,
        tally.hierarchies
    );
}
