//! The differential harness: every QP the generator ([`crate::qpgen`]) produces is solved by
//! both of Fulcrum's solvers — the dense active-set solver warm along its scenario (as the
//! controller runs it) and fresh (cold), and clarabel — and each answer is judged by the
//! independent KKT certificate ([`crate::kkt`]). Shared by the CI test
//! (`tests/tests/differential.rs`) and the bench (`tests/examples/differential.rs`).
//!
//! Two answers disagree when they differ by more than [`DISAGREEMENT`] relative to the
//! clarabel answer's largest component. When a level's least-squares rows do not determine
//! x (fewer rows than joints, or numerically rank-deficient: a higher priority level), the
//! optimal x is not unique and the comparison is on the task values A·x, which are (the
//! objective is strictly convex in A·x; docs/engine.md, "Priorities"). For each
//! disagreement the certificate says who is wrong: the answer that fails it, or, if both
//! pass, neither (the lower objective is reported).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use fulcrum_clarabel::ClarabelSolver;
use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::qpfile::{self, Instance};
use fulcrum_core::{Qp, SolveStatus, Solver};
use nalgebra::DVector;
use serde_json::{json, Map, Value};

use crate::kkt::{certify, Certificate, Tolerances};
use crate::qpgen::{Case, Generator, Scenario};

/// Relative difference above which two answers disagree.
pub const DISAGREEMENT: f64 = 1e-6;

/// Below this ratio σ_min/σ_max of a level's least-squares rows, x is taken as not
/// determined by the objective (cond(A) > 10¹⁰ would amplify rounding alone past
/// [`DISAGREEMENT`]), and answers are compared by their task values.
pub const RANK_TOLERANCE: f64 = 1e-10;

/// One solver's answer to one QP.
#[derive(Clone, Debug)]
pub struct Answer {
    /// The solver's status.
    pub status: SolveStatus,
    /// Its own words.
    pub detail: String,
    /// The answer, when solved.
    pub x: Option<DVector<f64>>,
    /// The certificate of the answer, when solved.
    pub cert: Option<Certificate>,
    /// Wall time of the solve, µs.
    pub micros: f64,
}

impl Answer {
    /// Solved and certified.
    pub fn passes(&self) -> bool {
        self.cert.as_ref().is_some_and(|c| c.passes)
    }
    /// Solved by a regularized solve and feasible: a stationarity residual is then the
    /// tie-break's λ·x (`fulcrum_core::dense::REGULARIZATION`), which the certificate
    /// cannot tell from a wrong answer where the level's objective is rounding-sized.
    pub fn feasible_regularized(&self) -> bool {
        self.regularized() && self.cert.as_ref().is_some_and(|c| c.feasible)
    }
    /// The dense solve was regularized (its own words say so).
    pub fn regularized(&self) -> bool {
        self.detail.contains("regularized")
    }
    /// The solver said `Solved`.
    pub fn solved(&self) -> bool {
        self.status == SolveStatus::Solved
    }
}

fn solve(solver: &mut dyn Solver, qp: &Qp, tol: &Tolerances) -> Answer {
    let mut x = DVector::zeros(qp.n());
    let t0 = Instant::now();
    let info = solver.solve(qp, &mut x);
    let micros = t0.elapsed().as_secs_f64() * 1e6;
    let solved = info.status == SolveStatus::Solved;
    Answer {
        cert: solved.then(|| certify(qp, &x, tol)),
        x: solved.then_some(x),
        status: info.status,
        detail: info.detail.into_owned(),
        micros,
    }
}

/// Which dense answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DenseRun {
    /// Warm along the scenario's ticks (one solver object per level, as in the controller).
    Warm,
    /// A fresh solver object.
    Cold,
}

impl DenseRun {
    /// `warm` or `cold`.
    pub fn name(self) -> &'static str {
        match self {
            DenseRun::Warm => "warm",
            DenseRun::Cold => "cold",
        }
    }
}

/// Who the certificate says is wrong, when two answers disagree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verdict {
    /// The dense answer fails the certificate; clarabel's passes.
    DenseWrong,
    /// Both pass, and clarabel's objective is lower beyond rounding: the dense answer is
    /// the less accurate.
    DenseInaccurate,
    /// As `DenseInaccurate` (or both failing the certificate, the dense answer feasible),
    /// but the dense solve was regularized (a level with fewer objective rows than joints,
    /// or numerically singular): its objective carries the documented O(λ‖x_s‖²) of the
    /// tie-break towards the smallest step (`fulcrum_core::dense::REGULARIZATION`).
    DenseRegularized,
    /// Neither passes, and the dense answer is infeasible or its objective higher.
    BothFail,
    /// Neither passes the certificate, but the dense answer is feasible and its objective
    /// is no higher than clarabel's: the certificate is inconclusive (its stationarity
    /// measure at a level whose objective is rounding-sized, ≈ 10⁻¹⁷, where every term is
    /// rounding), and the dense answer is the better one.
    Inconclusive,
    /// Both pass, and clarabel's objective is lower, but no lower than its violations of
    /// the dense answer's active constraints buy ([`QpResult::violation_explains_gap`]):
    /// an interior-point answer just outside the feasible set (a polytope as small as its
    /// tolerance, ε of 10⁻¹⁰ m; a bound at 0 with a multiplier of 10⁴) buys objective with
    /// the violation, which shows nothing against the feasible dense answer.
    ClarabelRelaxed,
    /// Both pass with objectives equal to rounding ([`OBJECTIVE_TIE`]): the QP does not
    /// pin x to [`DISAGREEMENT`] (conditioning); nobody is shown wrong.
    Undecided,
    /// Both pass, and the dense objective is lower beyond rounding: clarabel's answer is
    /// the less accurate.
    ClarabelInaccurate,
    /// Clarabel's answer fails the certificate; the dense one passes.
    ClarabelWrong,
}

/// The dense solver's primal tolerance (`fulcrum_dense_qp::Settings::primal_tol`).
pub const DENSE_PRIMAL_TOL: f64 = 1e-9;

/// Relative objective gap (against `|½xᵀPx| + |qᵀx|`) below which two objective values are
/// equal. Not the rounding of evaluating them (≈ ε·n ≈ 2·10⁻¹⁵ of that scale) but the
/// certificate's own resolution: two answers that both pass it are optimal to its
/// stationarity tolerance (1e-8, [`Tolerances::stationarity`]), which bounds their
/// suboptimality to about that fraction of the objective's scale; a smaller gap between two
/// certified answers shows neither wrong.
pub const OBJECTIVE_TIE: f64 = 1e-8;

impl Verdict {
    /// Short description for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Verdict::DenseWrong => "dense wrong (fails the certificate, clarabel passes)",
            Verdict::DenseInaccurate => "dense inaccurate (both pass, clarabel's objective lower)",
            Verdict::DenseRegularized => {
                "dense regularized (both pass, clarabel's objective lower by the tie-break's O(λ))"
            }
            Verdict::BothFail => "both fail the certificate",
            Verdict::Inconclusive => {
                "inconclusive (both fail the certificate; dense feasible with the lower objective)"
            }
            Verdict::ClarabelRelaxed => {
                "clarabel relaxed (both pass; clarabel's lower objective comes with a violation)"
            }
            Verdict::Undecided => "undecided (both pass, objectives equal to rounding)",
            Verdict::ClarabelInaccurate => "clarabel inaccurate (both pass, dense objective lower)",
            Verdict::ClarabelWrong => "clarabel wrong (fails the certificate, dense passes)",
        }
    }
    /// Whether the dense answer is not shown to be the right one (a finding against the
    /// dense solver: what the CI test refuses and the bench saves).
    pub fn against_dense(self) -> bool {
        matches!(
            self,
            Verdict::DenseWrong | Verdict::DenseInaccurate | Verdict::BothFail
        )
    }
}

/// What is wrong with one QP's answers.
#[derive(Clone, Debug, PartialEq)]
pub enum Finding {
    /// A dense answer and clarabel's differ by more than [`DISAGREEMENT`].
    Disagreement {
        /// Which dense answer.
        run: DenseRun,
        /// The relative difference.
        relative: f64,
        /// Who is wrong.
        verdict: Verdict,
    },
    /// The dense solver did not solve a QP that clarabel solved with a passing certificate.
    DenseFailure {
        /// Which dense run.
        run: DenseRun,
    },
    /// The dense solver said `Solved`, but its answer fails the certificate.
    DenseUncertified {
        /// Which dense run.
        run: DenseRun,
    },
}

impl Finding {
    /// Whether the finding is against the dense solver: a failure on a QP clarabel solves
    /// with a passing certificate, an uncertified dense answer, or a disagreement in which
    /// the certificate does not show the dense answer right. The other disagreements (the
    /// dense answer certified, clarabel's not or with a higher objective; or both certified
    /// with equal objectives: an optimum the objective does not pin to 1e-6) are counted
    /// and reported, not refused.
    pub fn against_dense(&self) -> bool {
        match self {
            Finding::Disagreement { verdict, .. } => verdict.against_dense(),
            Finding::DenseFailure { .. } | Finding::DenseUncertified { .. } => true,
        }
    }

    /// Which dense answer it is about.
    pub fn run(&self) -> DenseRun {
        match self {
            Finding::Disagreement { run, .. }
            | Finding::DenseFailure { run }
            | Finding::DenseUncertified { run } => *run,
        }
    }

    /// Short name for file names and reports.
    pub fn kind(&self) -> String {
        match self {
            Finding::Disagreement { run, .. } => format!("disagreement-{}", run.name()),
            Finding::DenseFailure { run } => format!("dense-failure-{}", run.name()),
            Finding::DenseUncertified { run } => format!("dense-uncertified-{}", run.name()),
        }
    }
}

/// One generated QP with its answers.
#[derive(Clone, Debug)]
pub struct QpResult {
    /// Scene file.
    pub scene: &'static str,
    /// Case.
    pub case: Case,
    /// Run seed.
    pub seed: u64,
    /// Scenario index.
    pub index: u64,
    /// Tick within the scenario (1-based).
    pub tick: usize,
    /// Priority level (0-based, in controller order).
    pub level: usize,
    /// The QP.
    pub qp: Qp,
    /// Whether the objective determines x (else answers are compared by A·x).
    pub unique: bool,
    /// Dense, warm.
    pub warm: Answer,
    /// Dense, fresh.
    pub cold: Answer,
    /// Clarabel.
    pub clarabel: Answer,
}

impl QpResult {
    /// Where the QP comes from, enough to replay it: scene, case, seed, index, tick, level.
    pub fn location(&self) -> String {
        format!(
            "{} {} seed {} index {} tick {} level {}",
            self.scene,
            self.case.name(),
            self.seed,
            self.index,
            self.tick,
            self.level
        )
    }

    /// The dense answer of a run.
    pub fn dense(&self, run: DenseRun) -> &Answer {
        match run {
            DenseRun::Warm => &self.warm,
            DenseRun::Cold => &self.cold,
        }
    }

    /// Relative difference of a dense answer from clarabel's (both solved).
    pub fn difference(&self, run: DenseRun) -> Option<f64> {
        let xd = self.dense(run).x.as_ref()?;
        let xc = self.clarabel.x.as_ref()?;
        Some(relative_difference(&self.qp, self.unique, xd, xc))
    }

    /// A QP is known feasible when some answer passes the certificate.
    pub fn known_feasible(&self) -> bool {
        self.warm.passes() || self.cold.passes() || self.clarabel.passes()
    }

    /// What is wrong, if anything.
    pub fn findings(&self) -> Vec<Finding> {
        let mut out = Vec::new();
        for run in [DenseRun::Warm, DenseRun::Cold] {
            let d = self.dense(run);
            if let Some(relative) = self.difference(run) {
                if relative > DISAGREEMENT {
                    out.push(Finding::Disagreement {
                        run,
                        relative,
                        verdict: self.verdict(run),
                    });
                    continue;
                }
            }
            if !d.solved() && self.clarabel_proves_feasible() {
                out.push(Finding::DenseFailure { run });
            } else if d.solved() && !d.passes() && !d.feasible_regularized() {
                out.push(Finding::DenseUncertified { run });
            }
        }
        out
    }

    fn verdict(&self, run: DenseRun) -> Verdict {
        let (d, c) = (self.dense(run), &self.clarabel);
        let gap = self.objective_gap(run);
        let dense_feasible = d.cert.as_ref().is_some_and(|c| c.feasible);
        let dense_no_higher = dense_feasible && gap.is_some_and(|g| g <= OBJECTIVE_TIE);
        match (d.passes(), c.passes()) {
            (true, false) => Verdict::ClarabelWrong,
            (false, _) if dense_no_higher => Verdict::Inconclusive,
            (false, true) => Verdict::DenseWrong,
            (false, false) if d.feasible_regularized() => Verdict::DenseRegularized,
            (false, false) => Verdict::BothFail,
            (true, true) => {
                let gap = gap.unwrap_or(0.0);
                if gap.abs() <= OBJECTIVE_TIE {
                    Verdict::Undecided
                } else if gap < 0.0 {
                    Verdict::ClarabelInaccurate
                } else if self.violation_explains_gap(run) {
                    Verdict::ClarabelRelaxed
                } else if d.regularized() {
                    Verdict::DenseRegularized
                } else {
                    Verdict::DenseInaccurate
                }
            }
        }
    }

    /// Whether clarabel's lower objective is paid for by its violations: for a convex QP,
    /// weak duality with the dense answer's multipliers u gives `f(x_c) ≥ f(x_d) −
    /// Σ uᵢ·(max(0, −sᵢ(x_c)) + |sᵢ(x_d)|)` (stationarity aside, which the certificate
    /// bounds), so a gap no larger than that sum (plus the tie) shows nothing against the
    /// dense answer.
    pub fn violation_explains_gap(&self, run: DenseRun) -> bool {
        let (Some(cd), Some(xc), Some(cc)) = (
            self.dense(run).cert.as_ref(),
            self.clarabel.x.as_ref(),
            self.clarabel.cert.as_ref(),
        ) else {
            return false;
        };
        let Some(xd) = self.dense(run).x.as_ref() else {
            return false;
        };
        // Σ uᵢ·(violation of i at x_c + |slack of i at x_d|): the second term is the dense
        // answer's own complementarity gap (a constraint the certificate counts active
        // within its activity tolerance).
        let bought: f64 = cd
            .multipliers
            .iter()
            .map(|&(c, u)| {
                u.max(0.0)
                    * ((-crate::kkt::slack(&self.qp, c, xc)).max(0.0)
                        + crate::kkt::slack(&self.qp, c, xd).abs())
            })
            .sum();
        let scale = cd.objective_scale.max(cc.objective_scale);
        cd.objective - cc.objective <= bought + OBJECTIVE_TIE * scale
    }

    /// Clarabel's answer passes the certificate and holds every constraint to the dense
    /// solver's own primal tolerance ([`DENSE_PRIMAL_TOL`]) by the dense solver's own
    /// measure ([`dense_measure_violation`]): the QP is feasible by the measure the dense
    /// solver is held to. (A QP infeasible by 10⁻⁹ and feasible by 10⁻⁷, which the dense
    /// solver refuses and clarabel's tolerance admits, is counted apart:
    /// `Summary::dense_refused_marginal`.) The certificate's primal figure alone is not
    /// that measure: its ‖x‖ is floored by the box, so a violation of 6·10⁻⁷ m/s on a QP
    /// whose box reaches 728 rad/s read 8·10⁻¹⁰ (`suture_slu_dynamixel` i41123, proven
    /// infeasible, docs/dense-qp.md).
    pub fn clarabel_proves_feasible(&self) -> bool {
        self.clarabel.passes()
            && self
                .clarabel
                .cert
                .as_ref()
                .is_some_and(|c| c.primal <= DENSE_PRIMAL_TOL)
            && self
                .clarabel
                .x
                .as_ref()
                .is_some_and(|x| dense_measure_violation(&self.qp, x) <= DENSE_PRIMAL_TOL)
    }

    /// `(f_dense − f_clarabel) / (|½xᵀPx| + |qᵀx|)`, both answers certified.
    pub fn objective_gap(&self, run: DenseRun) -> Option<f64> {
        let cd = self.dense(run).cert.as_ref()?;
        let cc = self.clarabel.cert.as_ref()?;
        let scale = cd
            .objective_scale
            .max(cc.objective_scale)
            .max(f64::MIN_POSITIVE);
        Some((cd.objective - cc.objective) / scale)
    }
}

/// The largest violation of `x` by the dense solver's own measure (docs/dense-qp.md,
/// "Binding bounds"): a row `g·x ≥ h` against `|h| + Σ|g_j x_j| + 10⁻⁵·‖g‖₂(‖x‖₂ + r)`, a
/// bound against `|b| + |x_j| + 10⁻⁵(‖x‖₂ + r)`, where `r` stands for the dense solver's
/// ‖x0‖ (the rates the objective asks for: `max |bᵢ|/‖aᵢ‖₂` over the least-squares rows,
/// or `max |qⱼ|/Pⱼⱼ`); computed here from the QP alone.
pub fn dense_measure_violation(qp: &Qp, x: &DVector<f64>) -> f64 {
    let r = match &qp.ls {
        Some((a, b)) => (0..a.nrows())
            .map(|i| {
                let norm = a.row(i).norm();
                if norm > 0.0 {
                    b[i].abs() / norm
                } else {
                    0.0
                }
            })
            .fold(0.0f64, f64::max),
        None => (0..qp.n())
            .filter(|&j| qp.p[(j, j)] > 0.0)
            .map(|j| qp.q[j].abs() / qp.p[(j, j)])
            .fold(0.0f64, f64::max),
    };
    let floor = 1e-5 * (x.norm() + r);
    let mut worst = f64::NEG_INFINITY;
    for i in 0..qp.m() {
        let g = qp.g.row(i);
        let gx: f64 = g.iter().zip(x.iter()).map(|(a, b)| a * b).sum();
        let gabs: f64 = g.iter().zip(x.iter()).map(|(a, b)| (a * b).abs()).sum();
        let scale = qp.h[i].abs() + gabs + g.norm() * floor;
        if scale > 0.0 {
            worst = worst.max((qp.h[i] - gx) / scale);
        }
    }
    for j in 0..qp.n() {
        for (b, sign) in [(qp.lb[j], 1.0), (qp.ub[j], -1.0)] {
            if b.is_finite() {
                let scale = b.abs() + x[j].abs() + floor;
                if scale > 0.0 {
                    worst = worst.max(sign * (b - x[j]) / scale);
                }
            }
        }
    }
    worst
}

/// `max|x_d − x_c| / max(max|x_d|, max|x_c|, tiny)`, or the same on `A·x` when x is not
/// unique. Relative to the larger of the two, so that an answer of ≈ 0 against one of
/// 10⁻¹⁷ reads 1 (they differ completely), not 10¹⁶.
pub fn relative_difference(qp: &Qp, unique: bool, xd: &DVector<f64>, xc: &DVector<f64>) -> f64 {
    let (num, den) = match (&qp.ls, unique) {
        (Some((a, _)), false) => ((a * (xd - xc)).amax(), (a * xc).amax().max((a * xd).amax())),
        _ => ((xd - xc).amax(), xc.amax().max(xd.amax())),
    };
    num / den.max(f64::MIN_POSITIVE)
}

/// Whether the level's objective determines x: `A` has at least n rows and
/// σ_min/σ_max ≥ [`RANK_TOLERANCE`] (without least-squares rows: the same on P).
pub fn objective_determines_x(qp: &Qp) -> bool {
    let n = qp.n();
    let sv = match &qp.ls {
        Some((a, _)) if a.nrows() < n => return false,
        Some((a, _)) => a.clone().singular_values(),
        // σ(P) = σ(A)²: the same threshold on √σ.
        None => qp.p.clone().singular_values().map(f64::sqrt),
    };
    let (lo, hi) = (sv.min(), sv.max());
    hi > 0.0 && lo >= RANK_TOLERANCE * hi
}

/// Counts per (scene, case).
#[derive(Clone, Debug, Default)]
pub struct Cell {
    /// Scenarios.
    pub scenarios: usize,
    /// QPs.
    pub qps: usize,
    /// Disagreements (either dense run).
    pub disagreements: usize,
    /// Dense failures and uncertified dense answers.
    pub dense_problems: usize,
    /// QPs neither solver could solve (infeasible, both say so or fail).
    pub unsolved: usize,
    /// Total dense solve time, µs: warm along the scenario, and cold.
    pub dense_micros: [f64; 2],
}

/// The figures of a run.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    /// Per scene and case.
    pub cells: BTreeMap<(&'static str, Case), Cell>,
    /// Scenarios generated.
    pub scenarios: usize,
    /// QPs solved by both solvers.
    pub qps: usize,
    /// Scenarios the generator could not build or tick (a bug of the generator).
    pub generation_errors: Vec<String>,
    /// Disagreements by dense run and verdict.
    pub disagreements: BTreeMap<(DenseRun, Verdict), usize>,
    /// Worst relative difference of each dense run from clarabel, with where.
    pub worst_difference: BTreeMap<DenseRun, (f64, String)>,
    /// Dense failures (status ≠ Solved) on QPs known feasible.
    pub dense_failures: BTreeMap<DenseRun, usize>,
    /// Dense answers failing the certificate.
    pub dense_uncertified: BTreeMap<DenseRun, usize>,
    /// QPs the dense solver refused (status ≠ Solved) whose clarabel answer passes the
    /// certificate only with a violation above the dense tolerance (marginally infeasible).
    pub dense_refused_marginal: usize,
    /// Clarabel failures on QPs known feasible (a dense answer passes the certificate).
    pub clarabel_failures: usize,
    /// Clarabel answers (`Solved`) failing the certificate.
    pub clarabel_uncertified: usize,
    /// Worst stationarity of a dense answer (either run) and of a clarabel answer.
    pub worst_stationarity_dense: (f64, String),
    /// See `worst_stationarity_dense`.
    pub worst_stationarity_clarabel: (f64, String),
    /// Worst primal violation (scaled) of a dense / clarabel answer.
    pub worst_primal_dense: f64,
    /// See `worst_primal_dense`.
    pub worst_primal_clarabel: f64,
    /// QPs on which both solvers agree there is no answer (neither solved).
    pub both_unsolved: usize,
    /// Of those, how many both call infeasible.
    pub both_infeasible: usize,
    /// QPs whose objective does not determine x (compared by A·x).
    pub not_unique: usize,
    /// Solve time totals, µs: dense warm, dense cold, clarabel.
    pub micros: [f64; 3],
    /// Controller ticks whose own (dense, warm) solve failed.
    pub controller_failures: usize,
}

impl Summary {
    /// Adds one QP's results and returns its findings.
    pub fn record(&mut self, r: &QpResult) -> Vec<Finding> {
        let cell = self.cells.entry((r.scene, r.case)).or_default();
        cell.qps += 1;
        cell.dense_micros[0] += r.warm.micros;
        cell.dense_micros[1] += r.cold.micros;
        self.qps += 1;
        if !r.unique {
            self.not_unique += 1;
        }
        let here = r.location();
        self.micros[0] += r.warm.micros;
        self.micros[1] += r.cold.micros;
        self.micros[2] += r.clarabel.micros;
        for run in [DenseRun::Warm, DenseRun::Cold] {
            if let Some(d) = r.difference(run) {
                let w = self
                    .worst_difference
                    .entry(run)
                    .or_insert((0.0, String::new()));
                if d > w.0 {
                    *w = (d, here.clone());
                }
            }
            if let Some(c) = &r.dense(run).cert {
                if c.stationarity > self.worst_stationarity_dense.0 {
                    self.worst_stationarity_dense =
                        (c.stationarity, format!("{here} ({})", run.name()));
                }
                self.worst_primal_dense = self.worst_primal_dense.max(c.primal);
            }
        }
        if let Some(c) = &r.clarabel.cert {
            if c.stationarity > self.worst_stationarity_clarabel.0 {
                self.worst_stationarity_clarabel = (c.stationarity, here.clone());
            }
            self.worst_primal_clarabel = self.worst_primal_clarabel.max(c.primal);
        }
        let dense_ok = r.warm.passes() || r.cold.passes();
        if !r.clarabel.solved() && dense_ok {
            self.clarabel_failures += 1;
        }
        if r.clarabel.solved() && !r.clarabel.passes() {
            self.clarabel_uncertified += 1;
        }
        if !r.warm.solved() && r.clarabel.passes() && !r.clarabel_proves_feasible() {
            self.dense_refused_marginal += 1;
        }
        if !r.warm.solved() && !r.cold.solved() && !r.clarabel.solved() {
            self.both_unsolved += 1;
            cell.unsolved += 1;
            if r.warm.status == SolveStatus::Infeasible
                && r.clarabel.status == SolveStatus::Infeasible
            {
                self.both_infeasible += 1;
            }
        }
        let findings = r.findings();
        for f in &findings {
            match f {
                Finding::Disagreement { run, verdict, .. } => {
                    *self.disagreements.entry((*run, *verdict)).or_default() += 1;
                }
                Finding::DenseFailure { run } => *self.dense_failures.entry(*run).or_default() += 1,
                Finding::DenseUncertified { run } => {
                    *self.dense_uncertified.entry(*run).or_default() += 1
                }
            }
        }
        if findings
            .iter()
            .any(|f| matches!(f, Finding::Disagreement { .. }))
        {
            cell.disagreements += 1;
        }
        if findings
            .iter()
            .any(|f| !matches!(f, Finding::Disagreement { .. }))
        {
            cell.dense_problems += 1;
        }
        findings
    }

    /// Total disagreements (both dense runs).
    pub fn total_disagreements(&self) -> usize {
        self.disagreements.values().sum()
    }

    /// Disagreements in which the dense answer is not shown right (see
    /// [`Verdict::against_dense`]).
    pub fn disagreements_against_dense(&self) -> usize {
        self.disagreements
            .iter()
            .filter(|((_, v), _)| v.against_dense())
            .map(|(_, k)| k)
            .sum()
    }

    /// The summary as text.
    pub fn report(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} scenarios, {} QPs ({} with x not determined by the objective: compared by A·x)",
            self.scenarios, self.qps, self.not_unique
        );
        let _ = writeln!(
            s,
            "{:<22} {:<13} {:>9} {:>7} {:>8} {:>9} {:>8} {:>15}",
            "scene",
            "case",
            "scenarios",
            "QPs",
            "disagree",
            "dense bad",
            "unsolved",
            "warm/cold µs"
        );
        for ((scene, case), c) in &self.cells {
            let _ = writeln!(
                s,
                "{:<22} {:<13} {:>9} {:>7} {:>8} {:>9} {:>8} {:>15}",
                scene,
                case.name(),
                c.scenarios,
                c.qps,
                c.disagreements,
                c.dense_problems,
                c.unsolved,
                format!(
                    "{:.1}/{:.1}",
                    c.dense_micros[0] / c.qps.max(1) as f64,
                    c.dense_micros[1] / c.qps.max(1) as f64
                )
            );
        }
        let _ = writeln!(
            s,
            "disagreements > {DISAGREEMENT:e} relative: {}",
            self.total_disagreements()
        );
        for ((run, v), k) in &self.disagreements {
            let _ = writeln!(s, "  dense {}: {k} × {}", run.name(), v.describe());
        }
        for run in [DenseRun::Warm, DenseRun::Cold] {
            if let Some((d, at)) = self.worst_difference.get(&run) {
                let _ = writeln!(s, "worst difference, dense {}: {d:.3e} ({at})", run.name());
            }
        }
        let _ = writeln!(
            s,
            "dense failures on feasible QPs: warm {}, cold {}; dense answers failing the certificate: warm {}, cold {}",
            self.dense_failures.get(&DenseRun::Warm).unwrap_or(&0),
            self.dense_failures.get(&DenseRun::Cold).unwrap_or(&0),
            self.dense_uncertified.get(&DenseRun::Warm).unwrap_or(&0),
            self.dense_uncertified.get(&DenseRun::Cold).unwrap_or(&0),
        );
        let _ = writeln!(
            s,
            "dense refusals of QPs feasible only past the dense tolerance (clarabel primal > {DENSE_PRIMAL_TOL:e}): {}",
            self.dense_refused_marginal
        );
        let _ = writeln!(
            s,
            "clarabel failures on feasible QPs: {}; clarabel answers failing the certificate: {}",
            self.clarabel_failures, self.clarabel_uncertified
        );
        let _ = writeln!(
            s,
            "no answer from either solver: {} ({} called infeasible by both); controller ticks that failed: {}",
            self.both_unsolved, self.both_infeasible, self.controller_failures
        );
        let _ = writeln!(
            s,
            "worst stationarity: dense {:.2e} ({}), clarabel {:.2e} ({})",
            self.worst_stationarity_dense.0,
            self.worst_stationarity_dense.1,
            self.worst_stationarity_clarabel.0,
            self.worst_stationarity_clarabel.1
        );
        let _ = writeln!(
            s,
            "worst scaled primal violation: dense {:.2e}, clarabel {:.2e}",
            self.worst_primal_dense, self.worst_primal_clarabel
        );
        let q = self.qps.max(1) as f64;
        let _ = writeln!(
            s,
            "mean solve time, µs: dense warm {:.1}, dense cold {:.1}, clarabel {:.1}",
            self.micros[0] / q,
            self.micros[1] / q,
            self.micros[2] / q
        );
        if !self.generation_errors.is_empty() {
            let _ = writeln!(s, "generation errors: {}", self.generation_errors.len());
            for e in self.generation_errors.iter().take(5) {
                let _ = writeln!(s, "  {e}");
            }
        }
        s
    }
}

/// Solves every QP of a scenario with both solvers: dense warm (one object per level, kept
/// along the ticks), dense cold (a fresh object per QP), clarabel (one object per level,
/// updated in place, as the controller would hold it).
pub fn solve_scenario(sc: &Scenario, tol: &Tolerances) -> Vec<QpResult> {
    let mut warm: Vec<Option<DenseSolver>> = Vec::new();
    let mut clar: Vec<Option<ClarabelSolver>> = Vec::new();
    let mut out = Vec::new();
    for t in &sc.ticks {
        for (level, qp) in t.qps.iter().enumerate() {
            if warm.len() <= level {
                warm.resize_with(level + 1, || None);
                clar.resize_with(level + 1, || None);
            }
            let w = warm[level].get_or_insert_with(|| DenseSolver::new(qp, DenseForm::Hessian));
            let mut fresh = DenseSolver::new(qp, DenseForm::Hessian);
            // Which solve goes first alternates: the first pays for bringing the QP's
            // rows into cache, which made the warm solve (always first before) read
            // slower than the cold one.
            let (warm_answer, cold_answer) =
                if (sc.index + t.tick as u64 + level as u64).is_multiple_of(2) {
                    let w_a = solve(w, qp, tol);
                    (w_a, solve(&mut fresh, qp, tol))
                } else {
                    let c_a = solve(&mut fresh, qp, tol);
                    (solve(w, qp, tol), c_a)
                };
            let c = clar[level].get_or_insert_with(ClarabelSolver::new);
            let banded = Qp {
                held_pairs: 0,
                ..qp.clone()
            };
            let clarabel = if std::env::var_os("DIFF_BANDED").is_some() {
                solve(c, &banded, tol)
            } else {
                solve(c, qp, tol)
            };
            out.push(QpResult {
                scene: sc.scene,
                case: sc.case,
                seed: sc.seed,
                index: sc.index,
                tick: t.tick,
                level,
                unique: objective_determines_x(qp),
                qp: qp.clone(),
                warm: warm_answer,
                cold: cold_answer,
                clarabel,
            });
        }
    }
    out
}

/// Generates scenarios `indices` of a run with `seed`, solves and records them (every
/// disagreement is counted in the summary); calls `on_finding` for every QP with a finding
/// against the dense solver ([`Finding::against_dense`]).
pub fn run(
    generator: &mut Generator,
    seed: u64,
    indices: std::ops::Range<u64>,
    tol: &Tolerances,
    summary: &mut Summary,
    mut on_finding: impl FnMut(&QpResult, &[Finding]),
) {
    for index in indices {
        let sc = match generator.scenario(seed, index) {
            Ok(sc) => sc,
            Err(e) => {
                summary
                    .generation_errors
                    .push(format!("seed {seed} index {index}: {e}"));
                continue;
            }
        };
        summary.scenarios += 1;
        summary
            .cells
            .entry((sc.scene, sc.case))
            .or_default()
            .scenarios += 1;
        summary.controller_failures += sc
            .ticks
            .iter()
            .filter(|t| t.status != SolveStatus::Solved)
            .count();
        for r in solve_scenario(&sc, tol) {
            let against: Vec<Finding> = summary
                .record(&r)
                .into_iter()
                .filter(Finding::against_dense)
                .collect();
            if !against.is_empty() {
                on_finding(&r, &against);
            }
        }
    }
}

fn vec_json(x: &Option<DVector<f64>>) -> Value {
    match x {
        Some(x) => json!(x.iter().copied().collect::<Vec<_>>()),
        None => Value::Null,
    }
}

fn answer_json(a: &Answer) -> Value {
    json!({
        "status": a.status.name(),
        "detail": a.detail,
        "x": vec_json(&a.x),
        "primal": a.cert.as_ref().map(|c| c.primal),
        "stationarity": a.cert.as_ref().map(|c| c.stationarity),
        "objective": a.cert.as_ref().map(|c| c.objective),
        "passes": a.passes(),
    })
}

/// A one-line description of a finding.
pub fn describe(r: &QpResult, f: &Finding) -> String {
    let head = format!("{}: ", r.location());
    let ans = |a: &Answer| match &a.cert {
        Some(c) => format!(
            "{} (primal {:.1e}, stationarity {:.1e}, objective {:.6e})",
            a.status.name(),
            c.primal,
            c.stationarity,
            c.objective
        ),
        None => format!("{}: {}", a.status.name(), a.detail),
    };
    let body = match f {
        Finding::Disagreement {
            run,
            relative,
            verdict,
        } => format!(
            "dense {} differs from clarabel by {relative:.3e}: {}{}; dense {}, clarabel {}",
            run.name(),
            verdict.describe(),
            r.objective_gap(*run)
                .map_or(String::new(), |g| format!(" (objective gap {g:.1e})")),
            ans(r.dense(*run)),
            ans(&r.clarabel)
        ),
        Finding::DenseFailure { run } => format!(
            "dense {} did not solve a feasible QP: {}; clarabel {}",
            run.name(),
            ans(r.dense(*run)),
            ans(&r.clarabel)
        ),
        Finding::DenseUncertified { run } => format!(
            "dense {} answer fails the certificate: {}; clarabel {}",
            run.name(),
            ans(r.dense(*run)),
            ans(&r.clarabel)
        ),
    };
    head + &body
}

/// File name of a finding: scene, case, seed, index, tick, level.
pub fn finding_file_name(r: &QpResult) -> String {
    format!(
        "{}-{}-s{}-i{}-t{}-l{}.json",
        r.scene,
        r.case.name(),
        r.seed,
        r.index,
        r.tick,
        r.level
    )
}

/// Saves a QP with findings as a QP file (`fulcrum_core::qpfile`) in `dir`: `x` is the warm
/// dense answer (if any); the instance's extra keys hold both solvers' answers and
/// certificates, the findings and where the QP came from (replay: `Generator::scenario(seed,
/// index)`, then tick `tick`, level `level`).
pub fn save(dir: &Path, r: &QpResult, findings: &[Finding]) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join(finding_file_name(r));
    let mut extra = Map::new();
    extra.insert("scene".into(), json!(r.scene));
    extra.insert("case".into(), json!(r.case.name()));
    extra.insert("seed".into(), json!(r.seed));
    extra.insert("index".into(), json!(r.index));
    extra.insert("tick".into(), json!(r.tick));
    extra.insert("level".into(), json!(r.level));
    extra.insert("unique".into(), json!(r.unique));
    extra.insert("dense_warm".into(), answer_json(&r.warm));
    extra.insert("dense_cold".into(), answer_json(&r.cold));
    extra.insert("clarabel".into(), answer_json(&r.clarabel));
    extra.insert(
        "findings".into(),
        json!(findings.iter().map(|f| describe(r, f)).collect::<Vec<_>>()),
    );
    let inst = Instance {
        qp: r.qp.clone(),
        x_ref: None,
        x: r.warm.x.as_ref().map(|x| x.iter().copied().collect()),
        solve_us: None,
        extra,
    };
    let meta = json!({
        "source": "fulcrum-tests differential harness (tests/src/differential.rs)",
        "units": "SI",
        "replay": format!(
            "fulcrum_tests::qpgen::Generator::scenario({}, {}), tick {}, level {}",
            r.seed, r.index, r.tick, r.level
        ),
    });
    qpfile::write(&path, meta, &[inst]).map_err(|e| e.to_string())?;
    Ok(path)
}

/// Re-solves every instance of a QP file with a fresh dense solver (cold), with one dense
/// solver kept along the file (warm from the instance before, as along a run's ticks; the
/// first instance is cold in both) and with clarabel, and judges them as the harness does
/// ([`QpResult::findings`]): `Ok` with one line per instance when no instance has a
/// finding against the dense solver, `Err` with the findings otherwise.
pub fn recheck(path: &Path, tol: &Tolerances) -> Result<Vec<String>, Vec<String>> {
    let (_, instances) = qpfile::read(path).map_err(|e| vec![e.to_string()])?;
    let (mut ok, mut bad) = (Vec::new(), Vec::new());
    let mut along: Option<DenseSolver> = None;
    let mut shape = None;
    for (i, inst) in instances.iter().enumerate() {
        let qp = &inst.qp;
        // A solver is made for one shape: a file whose instances differ starts again.
        if shape != Some((qp.n(), qp.m(), qp.held_pairs)) {
            along = None;
            shape = Some((qp.n(), qp.m(), qp.held_pairs));
        }
        let warm_solver = along.get_or_insert_with(|| DenseSolver::new(qp, DenseForm::Hessian));
        let warm = solve(warm_solver, qp, tol);
        let cold = solve(&mut DenseSolver::new(qp, DenseForm::Hessian), qp, tol);
        let r = QpResult {
            scene: "saved",
            case: Case::Mixed,
            seed: 0,
            index: i as u64,
            tick: 0,
            level: 0,
            unique: objective_determines_x(qp),
            qp: qp.clone(),
            warm,
            cold,
            clarabel: solve(&mut ClarabelSolver::new(), qp, tol),
        };
        let here = format!("{} instance {i}", path.display());
        let against: Vec<String> = r
            .findings()
            .iter()
            .filter(|f| f.against_dense())
            .map(|f| format!("{here}: {}", describe(&r, f)))
            .collect();
        if against.is_empty() {
            ok.push(format!(
                "{here}: dense along the file {} ({}), alone {} ({}), clarabel {}",
                r.warm.status.name(),
                r.warm.detail,
                r.cold.status.name(),
                r.cold.detail,
                r.clarabel.status.name()
            ));
        } else {
            bad.extend(against);
        }
    }
    if bad.is_empty() {
        Ok(ok)
    } else {
        Err(bad)
    }
}
