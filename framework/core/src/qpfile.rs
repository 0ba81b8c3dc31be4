//! Reading and writing QP instance files in the format of `docs/qp-format.md`, so
//! that every QP Fulcrum solves can be replayed by any solver (ours, or the peers of
//! `framework/bench/peers.py`).
//!
//! ```text
//! { "meta": {...}, "instances": [ { "P": [[n×n]], "q": [n], "G": [[m×n]], "h": [m],
//!   "m_gen": k, "lb": [n], "ub": [n], "x_ref"?: [n], "x"?: [n], "solve_us"?: t, ... } ] }
//! ```
//! Rows `[0, m_gen)` of G are general rows; `[m_gen, m_gen+n)` are `x ≥ lb`; the rest
//! `−x ≥ −ub`. Infinite bounds are written as ±1e20 (the convention of the peers script)
//! and read back as ±∞. Fulcrum adds optional keys of its own: `A_ls`, `b_ls` (the least-squares
//! form, as in the corpus), `cones` (`[{"C": [[k×n]], "d": [k]}]`, `C x + d ∈ SOC`) and
//! `held_pairs` (the last `2·held_pairs` general rows hold a higher priority level's
//! optimum as bands; see [`Qp::held_pairs`]) with `held_point` (the level above's answer,
//! where a solver that eliminates the held rows starts: [`Qp::held_point`]). A reader that
//! ignores them solves the same problem with the held rows as plain inequality rows.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use serde_json::{json, Map, Value};

use crate::qp::Qp;

/// Magnitude written for an absent bound and read as infinite.
pub const INFINITE_BOUND: f64 = 1e20;

/// One instance of a QP file.
#[derive(Clone, Debug)]
pub struct Instance {
    /// The problem (bounds as `lb`/`ub`, general rows in `g`, `h`).
    pub qp: Qp,
    /// Certified optimum, when the file has one.
    pub x_ref: Option<Vec<f64>>,
    /// The writer's answer, when the file has one.
    pub x: Option<Vec<f64>>,
    /// The writer's solve time, µs.
    pub solve_us: Option<f64>,
    /// Other keys of the instance, kept as they are.
    pub extra: Map<String, Value>,
}

/// A problem with a QP file.
#[derive(Debug, Clone, PartialEq)]
pub struct QpFileError {
    /// The file.
    pub path: String,
    /// Instance index, if the problem is in one.
    pub instance: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for QpFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.instance {
            Some(i) => write!(f, "{}: instance {i}: {}", self.path, self.message),
            None => write!(f, "{}: {}", self.path, self.message),
        }
    }
}

impl std::error::Error for QpFileError {}

fn vec_of(v: &Value, key: &str) -> Result<Vec<f64>, String> {
    v.get(key)
        .and_then(Value::as_array)
        .ok_or_else(|| format!("`{key}` is missing or not an array"))?
        .iter()
        .map(|x| {
            x.as_f64()
                .ok_or_else(|| format!("`{key}` has a non-number"))
        })
        .collect()
}

fn mat_of(v: &Value, key: &str, cols: usize) -> Result<DMatrix<f64>, String> {
    let rows = v
        .get(key)
        .and_then(Value::as_array)
        .ok_or_else(|| format!("`{key}` is missing or not an array of rows"))?;
    let mut m = DMatrix::zeros(rows.len(), cols);
    for (i, r) in rows.iter().enumerate() {
        let r = r
            .as_array()
            .ok_or_else(|| format!("`{key}` row {i} is not an array"))?;
        if r.len() != cols {
            return Err(format!(
                "`{key}` row {i} has {} entries, expected {cols}",
                r.len()
            ));
        }
        for (j, x) in r.iter().enumerate() {
            m[(i, j)] = x
                .as_f64()
                .ok_or_else(|| format!("`{key}`[{i}][{j}] is not a number"))?;
        }
    }
    Ok(m)
}

fn bound(x: f64) -> f64 {
    if x >= INFINITE_BOUND {
        f64::INFINITY
    } else if x <= -INFINITE_BOUND {
        f64::NEG_INFINITY
    } else {
        x
    }
}

fn parse_instance(v: &Value) -> Result<Instance, String> {
    let q = vec_of(v, "q")?;
    let n = q.len();
    let p = mat_of(v, "P", n)?;
    if p.nrows() != n {
        return Err(format!("`P` has {} rows, expected {n}", p.nrows()));
    }
    let rows = Rows::of(v, n)?;
    let m_gen = rows.m_gen;
    let (lb, ub) = bounds_of(v, n, &rows)?;
    let ls = match (v.get("A_ls"), v.get("b_ls")) {
        (Some(_), Some(_)) => Some((mat_of(v, "A_ls", n)?, DVector::from_vec(vec_of(v, "b_ls")?))),
        _ => None,
    };
    let cones = Cones::of(v, n)?;
    let mut qp = Qp::zeros(n, m_gen, 0, cones.dims);
    qp.p.copy_from(&p);
    qp.q.copy_from_slice(&q);
    qp.ls = ls;
    qp.g.copy_from(&rows.g.rows(0, m_gen));
    qp.h.copy_from_slice(&rows.h[..m_gen]);
    qp.lb.copy_from_slice(&lb);
    qp.ub.copy_from_slice(&ub);
    for (i, r) in cones.c_rows.iter().enumerate() {
        for (j, x) in r.iter().enumerate() {
            qp.c[(i, j)] = *x;
        }
    }
    qp.d.copy_from_slice(&cones.d);
    if let Some(k) = held_pairs_of(v, m_gen)? {
        qp.held_pairs = k;
    }
    if let Some(y) = held_point_of(v, n)? {
        qp.held_point.copy_from_slice(&y);
    }
    let opt = |k: &str| v.get(k).map(|_| vec_of(v, k)).transpose();
    let extra = extra_keys(v);
    Ok(Instance {
        qp,
        x_ref: opt("x_ref")?,
        x: opt("x")?,
        solve_us: v.get("solve_us").and_then(Value::as_f64),
        extra,
    })
}

/// An instance's `G` and `h` as written: its general rows, then (without `lb`/`ub`) its
/// bound rows.
struct Rows {
    g: DMatrix<f64>,
    h: Vec<f64>,
    /// How many of them are general rows.
    m_gen: usize,
}

impl Rows {
    fn of(v: &Value, n: usize) -> Result<Self, String> {
        let g_all = mat_of(v, "G", n)?;
        let h_all = vec_of(v, "h")?;
        if h_all.len() != g_all.nrows() {
            return Err(format!(
                "`h` has {} entries, `G` {} rows",
                h_all.len(),
                g_all.nrows()
            ));
        }
        let m_all = g_all.nrows();
        let m_gen = v
            .get("m_gen")
            .and_then(Value::as_u64)
            .map_or(m_all, |k| k as usize);
        if m_gen > m_all {
            return Err(format!("`m_gen` = {m_gen} exceeds the {m_all} rows of `G`"));
        }
        Ok(Rows {
            g: g_all,
            h: h_all,
            m_gen,
        })
    }
}

/// `lb` and `ub`: from those keys, else from the bound rows of `G`, `h`, else infinite.
fn bounds_of(v: &Value, n: usize, rows: &Rows) -> Result<(Vec<f64>, Vec<f64>), String> {
    let (m_all, m_gen, h_all) = (rows.g.nrows(), rows.m_gen, &rows.h);
    let (mut lb, mut ub) = (vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]);
    if v.get("lb").is_some() {
        lb = vec_of(v, "lb")?.into_iter().map(bound).collect();
        ub = vec_of(v, "ub")?.into_iter().map(bound).collect();
    } else if m_all >= m_gen + 2 * n {
        for i in 0..n {
            lb[i] = bound(h_all[m_gen + i]);
            ub[i] = bound(-h_all[m_gen + n + i]);
        }
    }
    if lb.len() != n || ub.len() != n {
        return Err(format!("`lb`/`ub` need {n} entries"));
    }
    Ok((lb, ub))
}

/// An instance's second-order cones, stacked: each one's size, the rows of `C`, and `d`.
struct Cones {
    dims: Vec<usize>,
    c_rows: Vec<Vec<f64>>,
    d: Vec<f64>,
}

impl Cones {
    fn of(v: &Value, n: usize) -> Result<Self, String> {
        let mut cone_dims = Vec::new();
        let (mut c_rows, mut d_all): (Vec<Vec<f64>>, Vec<f64>) = (Vec::new(), Vec::new());
        if let Some(cones) = v.get("cones").and_then(Value::as_array) {
            for cone in cones {
                let c = mat_of(cone, "C", n)?;
                let d = vec_of(cone, "d")?;
                if d.len() != c.nrows() || d.is_empty() {
                    return Err("a cone's `d` must match its `C` rows".into());
                }
                cone_dims.push(d.len());
                for i in 0..c.nrows() {
                    c_rows.push(c.row(i).iter().copied().collect());
                }
                d_all.extend(d);
            }
        }
        Ok(Cones {
            dims: cone_dims,
            c_rows,
            d: d_all,
        })
    }
}

/// `held_pairs`, when given, checked against the general rows that must hold them.
fn held_pairs_of(v: &Value, m_gen: usize) -> Result<Option<usize>, String> {
    let Some(k) = v.get("held_pairs").and_then(Value::as_u64) else {
        return Ok(None);
    };
    let k = k as usize;
    if 2 * k > m_gen {
        return Err(format!(
            "`held_pairs` = {k} needs {} general rows, `m_gen` is {m_gen}",
            2 * k
        ));
    }
    Ok(Some(k))
}

/// `held_point` (the answer of the level above, [`Qp::held_point`]), when given: n
/// numbers. Without it the point is zeros, and a solver that eliminates the held rows
/// starts the level elsewhere than the run did.
fn held_point_of(v: &Value, n: usize) -> Result<Option<Vec<f64>>, String> {
    if v.get("held_point").is_none() {
        return Ok(None);
    }
    // JSON numbers are finite (serde_json refuses 1e400 and writes ±∞ as null, which
    // `vec_of` refuses as a non-number): the length is what is left to check.
    let y = vec_of(v, "held_point")?;
    if y.len() != n {
        return Err(format!(
            "`held_point` has {} entries, the problem has n = {n} unknowns",
            y.len()
        ));
    }
    Ok(Some(y))
}

/// The instance's keys this format does not know, kept to be written back.
fn extra_keys(v: &Value) -> Map<String, Value> {
    let known = [
        "P",
        "q",
        "G",
        "h",
        "m_gen",
        "lb",
        "ub",
        "A_ls",
        "b_ls",
        "cones",
        "x_ref",
        "x",
        "solve_us",
        "held_pairs",
        "held_point",
    ];
    v.as_object()
        .map(|o| {
            o.iter()
                .filter(|(k, _)| !known.contains(&k.as_str()))
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect()
        })
        .unwrap_or_default()
}

/// Reads a QP file: its `meta` object and its instances.
pub fn read(path: &Path) -> Result<(Value, Vec<Instance>), QpFileError> {
    let err = |instance, message: String| QpFileError {
        path: path.display().to_string(),
        instance,
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(None, e.to_string()))?;
    let doc: Value =
        serde_json::from_str(&text).map_err(|e| err(None, format!("not JSON: {e}")))?;
    let list = doc
        .get("instances")
        .and_then(Value::as_array)
        .ok_or_else(|| err(None, "no `instances` array".into()))?;
    let mut out = Vec::with_capacity(list.len());
    for (i, v) in list.iter().enumerate() {
        out.push(parse_instance(v).map_err(|m| err(Some(i), m))?);
    }
    Ok((doc.get("meta").cloned().unwrap_or(Value::Null), out))
}

fn rows(m: &DMatrix<f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| json!(m.row(i).iter().copied().collect::<Vec<_>>()))
            .collect(),
    )
}

fn finite_or(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else if x > 0.0 {
        INFINITE_BOUND
    } else {
        -INFINITE_BOUND
    }
}

/// One instance as JSON, bounds appended as rows as the format says.
pub fn instance_json(inst: &Instance) -> Value {
    let qp = &inst.qp;
    let n = qp.n();
    let mut g = rows(&qp.g);
    let mut h: Vec<f64> = qp.h.iter().copied().collect();
    if let Value::Array(gr) = &mut g {
        for i in 0..n {
            let mut r = vec![0.0; n];
            r[i] = 1.0;
            gr.push(json!(r));
            h.push(finite_or(qp.lb[i]));
        }
        for i in 0..n {
            let mut r = vec![0.0; n];
            r[i] = -1.0;
            gr.push(json!(r));
            h.push(-finite_or(qp.ub[i]));
        }
    }
    let mut o = Map::new();
    o.insert("P".into(), rows(&qp.p));
    o.insert("q".into(), json!(qp.q.iter().copied().collect::<Vec<_>>()));
    o.insert("G".into(), g);
    o.insert("h".into(), json!(h));
    o.insert("m_gen".into(), json!(qp.m()));
    if qp.held_pairs > 0 {
        o.insert("held_pairs".into(), json!(qp.held_pairs));
        o.insert(
            "held_point".into(),
            json!(qp.held_point.iter().copied().collect::<Vec<_>>()),
        );
    }
    o.insert(
        "lb".into(),
        json!(qp.lb.iter().map(|x| finite_or(*x)).collect::<Vec<_>>()),
    );
    o.insert(
        "ub".into(),
        json!(qp.ub.iter().map(|x| finite_or(*x)).collect::<Vec<_>>()),
    );
    if let Some((a, b)) = &qp.ls {
        o.insert("A_ls".into(), rows(a));
        o.insert("b_ls".into(), json!(b.iter().copied().collect::<Vec<_>>()));
    }
    if qp.has_cones() {
        let mut cones = Vec::new();
        let mut r0 = 0;
        for &k in &qp.cone_dims {
            cones.push(json!({
                "C": rows(&qp.c.rows(r0, k).into_owned()),
                "d": qp.d.rows(r0, k).iter().copied().collect::<Vec<_>>(),
            }));
            r0 += k;
        }
        o.insert("cones".into(), Value::Array(cones));
    }
    if let Some(x) = &inst.x_ref {
        o.insert("x_ref".into(), json!(x));
    }
    if let Some(x) = &inst.x {
        o.insert("x".into(), json!(x));
    }
    if let Some(t) = inst.solve_us {
        o.insert("solve_us".into(), json!(t));
    }
    for (k, v) in &inst.extra {
        o.insert(k.clone(), v.clone());
    }
    Value::Object(o)
}

/// Writes a QP file.
pub fn write(path: &Path, meta: Value, instances: &[Instance]) -> Result<(), QpFileError> {
    let file = fulcrum_types::file::create_output(path).map_err(|e| QpFileError {
        path: path.display().to_string(),
        instance: None,
        message: e.to_string(),
    })?;
    write_to(file, path, meta, instances)
}

/// As [`write`], into a file opened before (a run opens its `--dump-qp` file before its
/// first tick, so an unwritable path is refused before anything moves); `path` names it
/// in errors.
pub fn write_to(
    mut file: std::fs::File,
    path: &Path,
    meta: Value,
    instances: &[Instance],
) -> Result<(), QpFileError> {
    use std::io::Write;
    let doc = json!({
        "meta": meta,
        "instances": instances.iter().map(instance_json).collect::<Vec<_>>(),
    });
    let err = |message: String| QpFileError {
        path: path.display().to_string(),
        instance: None,
        message,
    };
    let text = serde_json::to_string(&doc).map_err(|e| err(e.to_string()))?;
    file.write_all(text.as_bytes())
        .and_then(|_| file.flush())
        .map_err(|e| err(e.to_string()))
}

/// Relative error `max|x − x_ref| / max|x_ref|` used throughout the corpus tests.
pub fn relative_error(x: &[f64], x_ref: &[f64]) -> f64 {
    let num = x
        .iter()
        .zip(x_ref)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let den = x_ref.iter().map(|a| a.abs()).fold(0.0, f64::max);
    if den == 0.0 {
        num
    } else {
        num / den
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level below the first: one held pair (two general rows) on two unknowns.
    fn held_level() -> Instance {
        let mut qp = Qp::zeros(2, 2, 0, Vec::new());
        qp.p.fill_with_identity();
        qp.g[(0, 0)] = 1.0;
        qp.g[(1, 0)] = -1.0;
        qp.h[0] = 0.25 - 1e-9;
        qp.h[1] = -0.25 - 1e-9;
        qp.lb.fill(-1.0);
        qp.ub.fill(1.0);
        qp.held_pairs = 1;
        qp.held_point.copy_from_slice(&[0.25, -0.1 / 3.0]);
        Instance {
            qp,
            x_ref: None,
            x: None,
            solve_us: None,
            extra: Map::new(),
        }
    }

    #[test]
    fn a_held_level_keeps_its_point_bit_for_bit() {
        let inst = held_level();
        let back = parse_instance(&instance_json(&inst)).expect("reads back");
        assert_eq!(back.qp.held_pairs, 1);
        assert_eq!(back.qp.held_point, inst.qp.held_point);
        assert!(!back.extra.contains_key("held_point"), "{:?}", back.extra);
    }

    #[test]
    fn a_held_point_of_the_wrong_length_or_not_numbers_is_refused() {
        let mut v = instance_json(&held_level());
        v["held_point"] = json!([0.25]);
        let e = parse_instance(&v).expect_err("one entry for two unknowns");
        assert!(
            e.contains("`held_point` has 1 entries") && e.contains("n = 2"),
            "{e}"
        );
        // serde_json writes a non-finite float as null: read as a non-number.
        v["held_point"] = json!([0.25, f64::INFINITY]);
        let e = parse_instance(&v).expect_err("a non-finite entry");
        assert!(e.contains("`held_point` has a non-number"), "{e}");
    }
}
