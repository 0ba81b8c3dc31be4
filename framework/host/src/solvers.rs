//! The solvers a scene can name (`[optimizer] solver = ...`).

use fulcrum_core::dense::{DenseForm, DenseSolver};
use fulcrum_core::{Qp, Solver};

/// Solver names a scene may use.
pub const SOLVER_NAMES: &[&str] = &["auto", "clarabel", "dense"];

/// Fallback names a scene may use (`[optimizer] fallback = ...`, see [`make_fallback`]).
pub const FALLBACK_NAMES: &[&str] = &["auto", "clarabel", "dense", "none"];

/// Why a solver choice cannot take a problem.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverChoiceError {
    /// The solver asked for.
    pub solver: String,
    /// Why not.
    pub reason: String,
}

impl std::fmt::Display for SolverChoiceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "solver `{}`: {}", self.solver, self.reason)
    }
}

impl std::error::Error for SolverChoiceError {}

/// Makes the solver `name` for a problem shaped like `qp`: `auto` is the dense active-set
/// solver when the problem has no cones, clarabel otherwise.
pub fn make_solver(name: &str, qp: &Qp) -> Result<Box<dyn Solver>, SolverChoiceError> {
    match name {
        "auto" if !qp.has_cones() => Ok(Box::new(DenseSolver::new(qp, DenseForm::Hessian))),
        "auto" | "clarabel" => Ok(Box::new(fulcrum_clarabel::ClarabelSolver::new())),
        "dense" if qp.has_cones() => Err(SolverChoiceError {
            solver: "dense".into(),
            reason: "the problem has second-order cones, which the dense solver does not take; \
                     use `clarabel` or `auto`"
                .into(),
        }),
        "dense" => Ok(Box::new(DenseSolver::new(qp, DenseForm::Hessian))),
        other => Err(SolverChoiceError {
            solver: other.to_string(),
            reason: format!("unknown; one of: {}", SOLVER_NAMES.join(", ")),
        }),
    }
}

/// The fallback solver for a level shaped like `qp` whose primary is `primary` (a name
/// [`make_solver`] took): `auto` is the other one of dense and clarabel (none when the
/// primary is clarabel and the problem has cones, which only clarabel takes), `none` is no
/// fallback, and naming the primary itself is no fallback either (the same solver asked
/// twice gives the same answer).
pub fn make_fallback(
    primary: &str,
    fallback: &str,
    qp: &Qp,
) -> Result<Option<Box<dyn Solver>>, SolverChoiceError> {
    let primary_is_dense = matches!(primary, "dense") || (primary == "auto" && !qp.has_cones());
    let want = match fallback {
        "none" => return Ok(None),
        "auto" if primary_is_dense => "clarabel",
        "auto" if qp.has_cones() => return Ok(None),
        "auto" => "dense",
        other => other,
    };
    if (want == "dense") == primary_is_dense {
        return Ok(None);
    }
    make_solver(want, qp)
        .map(Some)
        .map_err(|e| SolverChoiceError {
            solver: format!("fallback {}", e.solver),
            reason: e.reason,
        })
}
