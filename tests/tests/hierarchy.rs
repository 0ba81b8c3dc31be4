//! Issue 23: random hierarchies (2-4 levels, rank-deficient and infeasible levels,
//! inequality tasks and bounds at every level) through the controller with the dense solver
//! and with clarabel, against the independent lexicographic reference of
//! `fulcrum_tests::hierarchy`: the dense solver within its bounds on every level and every
//! feasibility verdict as the reference's; clarabel's cascade as measured (below).
//!
//! `FULCRUM_HIERARCHIES=N` sets the count (default 2000 for the test suite; the figures in
//! docs/dense-qp.md are of 10,000 in release, as `--hierarchies 10000` of the differential
//! bench prints them).

use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::{Qp, SolveStatus, Solver};
use fulcrum_tests::hierarchy;
use nalgebra::{DMatrix, DVector};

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
    // The target: every level's optimal value within 10⁻⁹ of scale (seed 787 is
    // 1.25·10⁻⁹ off without the refinement of ill-conditioned held levels).
    assert!(
        tally.dense.beyond_target.is_empty(),
        "dense: levels beyond {:e}: {:?}",
        hierarchy::AGREEMENT,
        tally.dense.beyond_target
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

/// Level 0 of the family's seed 787: a square, full-rank objective with cond(A) = 6.8·10³,
/// met exactly (Ax = b) at ‖x‖ ≈ 4·10³. In Hessian form P = fl(AᵀA) moves the answer by
/// cond(A)²·ε; a level the levels below hold (`set_held_below`) is refined once from the
/// least-squares rows and lands at cond(A)·ε. Against the LU solution of Ax = b (partial
/// pivoting, a second method).
#[test]
fn an_ill_conditioned_level_held_below_is_refined_to_least_squares_accuracy() {
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.375, -0.875, -0.75, 1.25,
        1.25, 1.625, 0.125, 0.25,
        0.625, 0.75, 0.5, -1.75,
        0.375, -0.25, 0.0, -0.875,
    ]);
    let b = DVector::from_vec(vec![0.75, -0.25, 1.0, -1.375]);
    let exact = a.clone().lu().solve(&b).expect("A is invertible");
    let mut qp = Qp::zeros(4, 0, 4, Vec::new());
    qp.lb.fill(f64::NEG_INFINITY);
    qp.ub.fill(f64::INFINITY);
    qp.ls = Some((a, b));
    qp.update_from_ls();
    let error = |held_below: bool| {
        let mut solver = DenseSolver::new(&qp, DenseForm::Hessian);
        solver.set_held_below(held_below);
        let mut x = DVector::zeros(4);
        let info = solver.solve(&qp, &mut x);
        assert_eq!(info.status, SolveStatus::Solved, "{}", info.detail);
        assert_eq!(
            info.detail.contains("refined"),
            held_below,
            "{}",
            info.detail
        );
        (&x - &exact).amax() / exact.amax()
    };
    let (plain, refined) = (error(false), error(true));
    println!("relative error of x: Hessian form {plain:.2e}, refined {refined:.2e}");
    // Without the refinement the error is 6.3·10⁻¹⁰ (printed above): this fails then.
    assert!(refined <= 1e-12, "refined: {refined:e}");
}

/// Seeds the default 2,000 do not reach whose findings (at 10⁵ and 10⁶) were mended:
/// - 74385: a level's task parallel to the level above's left a reduced Hessian of 10⁻³⁴,
///   taken as positive definite, and an answer of 10¹⁷ (`zero_if_fixed`,
///   framework/core/src/dense.rs);
/// - 37443: the polish of a singular level judged the rank of `A Z` against itself, where
///   the working set left only directions A does not weigh: an answer of 3·10¹⁶, which the
///   row check refused (`RANK_CUT`, framework/core/src/polish.rs);
/// - 14608 (and 16279, 22833, 66878): the reference found no point in a hierarchy without
///   a single constraint, through nalgebra's SVD, which decomposed its level 0 wrongly
///   (`fulcrum_core::svd`);
/// - 409180 (10⁶): a free direction no row of the level weighs (every row's first two
///   entries equal, held with a row that has them too): its column of `A Z` was rounding,
///   the answer 10¹⁶ along it (`rows_in_free_directions`, framework/core/src/dense.rs);
/// - 12559, 78201, 95061, 39942 (10⁵): levels 1.0–3.5·10⁻⁹ of scale off, below the
///   reference's optimum, with a hard row missed by 4·10⁻¹² – 10⁻¹¹: the reduced rows'
///   rounding relaxation (`REDUCED_SLACK`, then 10⁻¹² of a row's terms) is a step of
///   relaxation/‖g Z‖ in the free directions, large where a row nearly lies in the held
///   rows' span (now 10⁻¹⁴: 4.2·10⁻¹⁰ the worst of 10⁵, 2.4·10⁻¹⁰ with 632548's mend);
/// - 632548 (10⁶): a joint whose bounds meet, its lower bound in the polish's working set,
///   came out 2·10⁻¹⁷ past the upper one, which then read as missed with no direction left
///   to add it: the polish gave up and level 0 kept its regularized answer, 9·10⁻⁹ below
///   the optimum with a row missed by 5.9·10⁻¹⁰ (`snap_fixed_members`,
///   framework/core/src/polish.rs);
/// - 224199, 688133 (10⁶): a level 0 of rank 3 in 4 × 4 whose Cholesky factor survived
///   with a pivot of rounding size, solved by the normal equations as if of full rank: the
///   task values held below were 1.5·10⁻⁹ off, and level 1 came out 5.5·10⁻⁸ below the
///   exact lexicographic optimum (rational arithmetic); now solved as a singular level
///   (`DenseSolver::singular_held_above`, framework/core/src/dense.rs);
/// - 563093, 752948 (10⁶): a member of the polish's working set dropped on a negative
///   multiplier, and the optimum without it, taken nearest the regularized answer, lay past
///   it along directions the level leaves free: it rejoined, and the polish cycled (563093:
///   two nearly parallel hard rows, period 4) until its passes ran out; the regularized
///   answer stood, 2.1·10⁻⁸ and 6.5·10⁻⁹ off (`Polish::retry_from_left_point`, framework/core/src/polish.rs:
///   that optimum taken again nearest the point the member left);
/// - 188697 (10⁶): a level held below, pinned by a hard row and two bounds, exact to
///   3·10⁻¹³ as solved, was then refined from its answer (`refine_objective`): the
///   correction's start, −P⁻¹∇f with ∇f the active normals' combination, carried the
///   rounding it was meant to remove, 3.7·10⁻⁹ along the row, and the levels below came
///   out 3·10⁻⁹ off (now refined only where no constraint is active);
/// - 224026 (10⁶): a square level 0, answers of 10³, its least scaled pivot 1.3·10⁻⁶, just
///   above where the refinement began (`REFINE_PIVOT`, then 10⁻⁶): the normal equations'
///   cond(P)·ε left the levels below 1.7·10⁻⁹ off;
/// - 776348 (10⁶): a square level 0 whose least scaled pivot, 2.7·10⁻⁵, understates its
///   conditioning (cond₁(P) = 1.7·10⁷): its levels below 1.5·10⁻⁹ off (`REFINE_PIVOT` now
///   10⁻⁴);
/// - 1550759 (seeds 10⁶–2·10⁶): level 0 with two proportional rows whose factor survived
///   with pivots of 1.4·10⁻⁷ and 8.8·10⁻¹⁰, above `UNIQUE`: refined, its answer moved by
///   0.1 along the null direction and was taken as the only optimum, and level 1 came out
///   2.5·10⁻² of scale above its optimum (`SINGULAR_STEP`: such a step makes the level a
///   singular one, regularized and polished);
/// - 1088887, 1136578 (seeds 10⁶–2·10⁶): a level held below with held rows of its own,
///   ill-conditioned in their free directions (1088887: square there, answers of 10⁴
///   4·10⁻⁵ off), was not refined; the levels below 1.5·10⁻⁸ and 1.3·10⁻⁹ off (now refined
///   in the free directions, `refine_reduced_objective`).
#[test]
fn hierarchies_found_beyond_the_default_count_stay_mended() {
    for seed in [
        74385, 37443, 14608, 16279, 22833, 66878, 409180, 12559, 78201, 95061, 39942, 632548,
        224199, 688133, 563093, 752948, 188697, 224026, 776348, 1550759, 1088887, 1136578,
    ] {
        let tally = hierarchy::run(seed..=seed);
        assert!(
            tally.hierarchies == 1
                && tally.infeasible == 0
                && tally.dense.disagreements.is_empty()
                && tally.dense.beyond_target.is_empty(),
            "seed {seed}: {}",
            tally.report()
        );
    }
}

/// A joint whose bounds meet (`lb = ub`, a fixed rate) is held with the held rows of a
/// level below the first, not left as two reduced rows a slab of width zero apart
/// (`hold_fixed_joints`, framework/core/src/dense.rs; the channel_slu finding of
/// docs/dense-qp.md, "Open findings", `channel_slu-mixed-s1-i2019-t1-t2-l1`). Seen from
/// outside: two unknowns, the row held from level 0 fixes x₀, the bounds fix x₁ at
/// 0.3: nothing is left free, so the level is the point the levels above and the bounds
/// fix (pinned), exactly; without the hold x₁ was a free direction of the reduced
/// problem and the level was solved there ("Solved (cold)").
#[test]
fn a_fixed_joint_is_held_with_the_levels_above() {
    let (c, tau, rate) = (0.7, 1e-8, 0.3);
    // Level 1: min ½‖x − (1, −1)‖², with level 0's row x₀ = c held as a band.
    let mut qp = Qp::zeros(2, 2, 2, Vec::new());
    qp.ls = Some((DMatrix::identity(2, 2), DVector::from_vec(vec![1.0, -1.0])));
    qp.update_from_ls();
    qp.g[(0, 0)] = 1.0;
    qp.h[0] = c - tau;
    qp.g[(1, 0)] = -1.0;
    qp.h[1] = -c - tau;
    qp.held_pairs = 1;
    qp.lb.copy_from_slice(&[-1.0, rate]);
    qp.ub.copy_from_slice(&[1.0, rate]);
    qp.held_point.copy_from_slice(&[c, rate]);
    let mut solver = DenseSolver::new(&qp, DenseForm::Hessian);
    let mut x = DVector::zeros(2);
    let info = solver.solve(&qp, &mut x);
    assert_eq!(info.status, SolveStatus::Solved, "{}", info.detail);
    assert!(info.detail.contains("pinned"), "{}", info.detail);
    assert_eq!(x[1], rate, "the fixed joint off its rate: {x}");
    assert!((x[0] - c).abs() <= 4.0 * f64::EPSILON * c, "{x}");
}

/// Level 0 of the shipped two-operator scene (12 rows on 16 joints: singular, solved
/// regularized and then polished) at the three ticks where the polish used to give up
/// (`tests/corpus/differential/two_slu_two_operators-level0-t153-t159-t171.json`; docs/
/// dense-qp.md, "Open findings"): the answer must be the level's exact optimum. Judged by
/// stationarity in least-squares form, `Aᵀ(Ax − b) = Σ uᵢnᵢ` with `u ≥ 0` on the active
/// constraints (non-negative least squares, the harness's `kkt::nnls`), relative to the
/// gradient's own terms `Σ|a_kj||r_k|`: the harness's certificate measures against
/// `|Px| + |q|`, which here are 10¹⁰ times the gradient (the operators' twists weigh
/// 10³ s/mm), and passes the regularized answers too, whose values were 1.2–2.2× the
/// optimum's (cold).
#[test]
fn a_singular_level_of_a_shipped_scene_is_polished_to_its_exact_optimum() {
    use fulcrum_tests::kkt::{nnls, slack, Constraint};
    let solved = solved_cold("two_slu_two_operators-level0-t153-t159-t171", 3);
    for (k, (inst, x, info)) in solved.iter().enumerate() {
        let qp = &inst.qp;
        let (a, b) = qp.ls.as_ref().expect("a least-squares level");
        let r = a * x - b;
        let grad = a.transpose() * &r;
        let terms = a.abs().transpose() * r.abs();
        let scale = terms.amax();
        // Active: within 10⁻⁹ of the constraint's own terms, or within the point's
        // rounding, 10⁻¹⁵ (≈ 5ε) of `‖row‖‖x‖`: a row `x₈ ≤ 1.73·10⁻¹⁶` met with a slack of
        // 10⁻¹⁸ by a point of norm 0.2 is at its bound, though 3·10⁻³ of its own terms.
        let rounding = 1e-15 * x.norm();
        let mut normals = Vec::new();
        for i in 0..qp.m() {
            let terms = qp.h[i].abs() + qp.g.row(i).abs().transpose().dot(&x.abs());
            let floor = rounding * qp.g.row(i).norm();
            if qp.h[i].is_finite() && slack(qp, Constraint::Row(i), x) <= 1e-9 * terms + floor {
                normals.push(qp.g.row(i).transpose());
            }
        }
        for j in 0..qp.n() {
            let mut e = DVector::zeros(qp.n());
            let floor = rounding;
            if slack(qp, Constraint::Lower(j), x) <= 1e-9 * (qp.lb[j].abs() + x[j].abs()) + floor {
                e[j] = 1.0;
                normals.push(e.clone());
            }
            if slack(qp, Constraint::Upper(j), x) <= 1e-9 * (qp.ub[j].abs() + x[j].abs()) + floor {
                e[j] = -1.0;
                normals.push(e);
            }
        }
        let n_mat = DMatrix::from_columns(&normals);
        let u = nnls(&n_mat, &grad);
        let off = (&grad - &n_mat * &u).amax();
        // 10⁻⁵: the polish accepts a point at 10⁻⁹ of the gradient's full terms
        // (|a_k·x| + |b_k| rather than |r_k|: 10⁴ times these here), which reads 4·10⁻⁷ to
        // 2.6·10⁻⁶ on this measure (rounding alone: 10⁻¹⁰); the regularized answers the
        // polish used to leave read 1.2·10⁻² on all three.
        assert!(
            off <= 1e-5 * scale,
            "instance {k} (tick {:?}): stationarity off by {off:e} against gradient terms {scale:e} ({} active): not the level's optimum ({})",
            inst.extra.get("tick"),
            normals.len(),
            info.detail
        );
    }
}

/// Level 0 of the shipped two-operator scene at ticks it can meet exactly (docs/dense-qp.md,
/// "Open findings"). Ticks 205, 206 and 209
/// (`tests/corpus/differential/two_slu_two_operators-level0-t205-t206-t209.json`): the
/// polish used to cycle there, a row joining because the point missed it and leaving on a
/// multiplier of rounding's size, until its passes ran out, and the regularized answer
/// stood (values 1.6–2.7·10⁻⁴ where 10⁻²⁴ is reachable). Tick 177
/// (`tests/corpus/differential/two_slu_two_operators-level0-t177.json`, solved alone): a
/// member dropped on a negative multiplier was missed by the optimum without it, taken
/// nearest the regularized answer, and rejoined; the regularized answer stood (value
/// 8.8·10⁻⁴) until that optimum was taken again from the point the member left
/// (`Polish::retry_from_left_point`, framework/core/src/polish.rs). Each answer must meet every objective
/// row to 10⁻¹² of its terms `|a_k||x| + |b_k|` (measured: ≤ 2.5·10⁻¹⁶ now, 7.4–9.5·10⁻⁷
/// and 1.7·10⁻⁶ before).
#[test]
fn a_level_a_shipped_scene_can_meet_is_met_to_rounding() {
    let mut solved = solved_cold("two_slu_two_operators-level0-t205-t206-t209", 3);
    solved.extend(solved_cold("two_slu_two_operators-level0-t177", 1));
    for (k, (inst, x, info)) in solved.iter().enumerate() {
        let qp = &inst.qp;
        let (a, b) = qp.ls.as_ref().expect("a least-squares level");
        let r = a * x - b;
        let terms = a.abs() * x.abs() + b.abs();
        let off = r.amax() / terms.amax();
        assert!(
            off <= 1e-12,
            "instance {k} (tick {:?}): an objective row missed by {off:e} of its terms: the level is not met ({})",
            inst.extra.get("tick"),
            info.detail
        );
    }
}

/// The `count` instances of the fixed finding `name` (tests/corpus/differential), each
/// solved cold by the dense solver, which must say solved: with their answers and reports.
fn solved_cold(
    name: &str,
    count: usize,
) -> Vec<(
    fulcrum_core::qpfile::Instance,
    DVector<f64>,
    fulcrum_core::SolveInfo,
)> {
    let file = fulcrum_tests::repo_root().join(format!("tests/corpus/differential/{name}.json"));
    let (_, insts) = fulcrum_core::qpfile::read(&file).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(insts.len(), count, "{}", file.display());
    let mut solved = Vec::new();
    for (k, inst) in insts.into_iter().enumerate() {
        let mut solver = DenseSolver::new(&inst.qp, DenseForm::Hessian);
        let mut x = DVector::zeros(inst.qp.n());
        let info = solver.solve(&inst.qp, &mut x);
        assert_eq!(
            info.status,
            SolveStatus::Solved,
            "{name} instance {k}: {}",
            info.detail
        );
        solved.push((inst, x, info));
    }
    solved
}
