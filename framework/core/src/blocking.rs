//! Which constraints and higher-level tasks keep a priority level from being met: the
//! conflict set across levels of `Controller::level_report`.
//!
//! At a level's optimum its objective's gradient `∇f = Aᵀ W² (A ṡ − b)` is balanced by
//! the normals of what holds it: the rows of the levels above (held at their optimal
//! values, either sign) and the constraint rows and rate bounds active at the answer. Each
//! normal's share of that balance, `|μᵢ|·‖nᵢ‖` from the least-norm least-squares fit of
//! `∇f` by the normals (each scaled to unit length), says how hard it pushes back; the
//! names of the tasks whose share is above [`SHARE`] of the largest are the level's
//! blockers, the largest first. A level that is met (`∇f` at rounding) has none.
//!
//! Least norm rather than an exact decomposition: where normals are dependent (a held row
//! and a constraint row along the same direction) the share is split between them and both
//! are named, which is what an explanation wants.

use nalgebra::{DMatrix, DVector};

use crate::svd::Svd;

/// A normal counts as blocking when its share is above this fraction of the largest.
pub const SHARE: f64 = 1e-6;

/// A level is met when `‖∇f‖` is below this fraction of its terms `‖Aᵀ W² |A ṡ| ‖ + ‖Aᵀ W² b‖`.
pub const MET: f64 = 1e-10;

/// The blocking names for gradient `grad` (with `scale` the size of its terms), given the
/// candidate normals with their owners' names.
pub fn blockers(
    grad: &DVector<f64>,
    scale: f64,
    normals: &[(String, DVector<f64>)],
) -> Vec<String> {
    let n = grad.len();
    if normals.is_empty() || grad.norm() <= MET * scale {
        return Vec::new();
    }
    let mut a = DMatrix::zeros(n, normals.len());
    for (c, (_, v)) in normals.iter().enumerate() {
        let len = v.norm();
        if len > 0.0 {
            a.set_column(c, &(v / len));
        }
    }
    let svd = Svd::new(&a);
    if !svd.converged {
        // The shares cannot be trusted (not seen on the harness's 10⁵ hierarchies since
        // columns count as orthogonal at r·ε, svd.rs): every candidate is named, none
        // ruled out.
        let mut all: Vec<String> = Vec::new();
        for (name, _) in normals {
            if !all.contains(name) {
                all.push(name.clone());
            }
        }
        return all;
    }
    let cut = 1e-12 * svd.singular_values.max();
    let mu = svd.solve(grad, cut);
    let largest = mu.amax();
    if largest == 0.0 {
        return Vec::new();
    }
    // Per owner, its largest share; owners in order of it.
    let mut shares: Vec<(String, f64)> = Vec::new();
    for ((name, _), m) in normals.iter().zip(mu.iter()) {
        let s = m.abs();
        if s <= SHARE * largest {
            continue;
        }
        match shares.iter_mut().find(|(o, _)| o == name) {
            Some(e) => e.1 = e.1.max(s),
            None => shares.push((name.clone(), s)),
        }
    }
    shares.sort_by(|x, y| y.1.total_cmp(&x.1));
    shares.into_iter().map(|(name, _)| name).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normals_that_balance_the_gradient_are_named_and_the_others_not() {
        // ∇f = (1, 1): balanced by e₀ (task "a") and e₁ (task "b"); "c" is orthogonal.
        let grad = DVector::from_vec(vec![1.0, 1.0, 0.0]);
        let normals = vec![
            ("a".to_string(), DVector::from_vec(vec![2.0, 0.0, 0.0])),
            ("b".to_string(), DVector::from_vec(vec![0.0, 1.0, 0.0])),
            ("c".to_string(), DVector::from_vec(vec![0.0, 0.0, 1.0])),
        ];
        let mut got = blockers(&grad, 1.0, &normals);
        got.sort();
        assert_eq!(got, ["a", "b"]);
        // Met: nothing blocks.
        assert!(blockers(&DVector::zeros(3), 1.0, &normals).is_empty());
    }
}
