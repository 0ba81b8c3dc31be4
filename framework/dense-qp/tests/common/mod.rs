//! Shared by the integration tests and the benchmark: a minimal JSON reader
//! (the crate keeps zero dependencies, dev ones included) and the QP corpus
//! of `docs/qp-format.md`.
#![allow(dead_code)]

use std::collections::BTreeMap;

/// A parsed JSON value (only what the corpus needs).
#[derive(Debug, Clone)]
pub enum Json {
    Null,
    Bool(bool),
    Num(f64),
    Str(String),
    Arr(Vec<Json>),
    Obj(BTreeMap<String, Json>),
}

impl Json {
    pub fn get(&self, key: &str) -> Option<&Json> {
        match self {
            Json::Obj(m) => m.get(key),
            _ => None,
        }
    }
    pub fn num(&self) -> f64 {
        match self {
            Json::Num(v) => *v,
            other => panic!("expected a number, got {other:?}"),
        }
    }
    pub fn arr(&self) -> &[Json] {
        match self {
            Json::Arr(v) => v,
            other => panic!("expected an array, got {other:?}"),
        }
    }
    pub fn vec(&self) -> Vec<f64> {
        self.arr().iter().map(Json::num).collect()
    }
    /// A list of rows, flattened row-major; returns (data, rows).
    pub fn mat(&self) -> (Vec<f64>, usize) {
        let rows = self.arr();
        let mut out = Vec::new();
        for r in rows {
            out.extend(r.vec());
        }
        (out, rows.len())
    }
}

pub fn parse_json(text: &str) -> Json {
    let mut p = Parser {
        s: text.as_bytes(),
        i: 0,
    };
    let v = p.value();
    p.ws();
    assert_eq!(p.i, p.s.len(), "trailing characters in JSON");
    v
}

struct Parser<'a> {
    s: &'a [u8],
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: u8) {
        self.ws();
        assert_eq!(
            self.s[self.i], c,
            "JSON: expected '{}' at {}",
            c as char, self.i
        );
        self.i += 1;
    }
    fn value(&mut self) -> Json {
        self.ws();
        match self.s[self.i] {
            b'{' => {
                self.i += 1;
                let mut m = BTreeMap::new();
                self.ws();
                if self.s[self.i] == b'}' {
                    self.i += 1;
                    return Json::Obj(m);
                }
                loop {
                    self.ws();
                    let k = self.string();
                    self.eat(b':');
                    let v = self.value();
                    m.insert(k, v);
                    self.ws();
                    let c = self.s[self.i];
                    self.i += 1;
                    if c == b'}' {
                        return Json::Obj(m);
                    }
                    assert_eq!(c, b',', "JSON: expected ',' or '}}'");
                }
            }
            b'[' => {
                self.i += 1;
                let mut v = Vec::new();
                self.ws();
                if self.s[self.i] == b']' {
                    self.i += 1;
                    return Json::Arr(v);
                }
                loop {
                    v.push(self.value());
                    self.ws();
                    let c = self.s[self.i];
                    self.i += 1;
                    if c == b']' {
                        return Json::Arr(v);
                    }
                    assert_eq!(c, b',', "JSON: expected ',' or ']'");
                }
            }
            b'"' => Json::Str(self.string()),
            b't' => {
                self.i += 4;
                Json::Bool(true)
            }
            b'f' => {
                self.i += 5;
                Json::Bool(false)
            }
            b'n' => {
                self.i += 4;
                Json::Null
            }
            _ => {
                let start = self.i;
                while self.i < self.s.len()
                    && matches!(
                        self.s[self.i],
                        b'0'..=b'9'
                            | b'-'
                            | b'+'
                            | b'.'
                            | b'e'
                            | b'E'
                            | b'I'
                            | b'n'
                            | b'f'
                            | b'i'
                            | b't'
                            | b'y'
                            | b'N'
                            | b'a'
                    )
                {
                    self.i += 1;
                }
                let t = std::str::from_utf8(&self.s[start..self.i]).unwrap();
                let v = match t {
                    "Infinity" => f64::INFINITY,
                    "-Infinity" => f64::NEG_INFINITY,
                    "NaN" => f64::NAN,
                    _ => t
                        .parse()
                        .unwrap_or_else(|_| panic!("JSON: bad number {t:?}")),
                };
                Json::Num(v)
            }
        }
    }
    fn string(&mut self) -> String {
        self.eat(b'"');
        let mut out = String::new();
        while self.s[self.i] != b'"' {
            if self.s[self.i] == b'\\' {
                self.i += 1;
                match self.s[self.i] {
                    b'n' => out.push('\n'),
                    b't' => out.push('\t'),
                    b'u' => {
                        let h = std::str::from_utf8(&self.s[self.i + 1..self.i + 5]).unwrap();
                        out.push(
                            char::from_u32(u32::from_str_radix(h, 16).unwrap()).unwrap_or('?'),
                        );
                        self.i += 4;
                    }
                    c => out.push(c as char),
                }
                self.i += 1;
            } else {
                // Copy a run of plain bytes (keeps UTF-8 intact).
                let start = self.i;
                while self.s[self.i] != b'"' && self.s[self.i] != b'\\' {
                    self.i += 1;
                }
                out.push_str(std::str::from_utf8(&self.s[start..self.i]).unwrap());
            }
        }
        self.i += 1;
        out
    }
}

/// One corpus instance, in every form the solver can take it.
#[derive(Debug, Clone)]
pub struct Instance {
    pub n: usize,
    /// All rows (bounds included), as in the file.
    pub m: usize,
    /// General rows only.
    pub m_gen: usize,
    pub p: Vec<f64>,
    pub q: Vec<f64>,
    pub g: Vec<f64>,
    pub h: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
    pub a_ls: Vec<f64>,
    pub b_ls: Vec<f64>,
    pub r_ls: usize,
    pub x_ref: Vec<f64>,
}

/// The repository's QP corpus (docs/qp-format.md).
pub const CORPUS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/qp-corpus/");

/// The instances of `file`: the corpus is part of the repository, so a missing or
/// unreadable file fails the test that asked for it.
pub fn load_corpus(file: &str) -> Vec<Instance> {
    let path = format!("{CORPUS_DIR}{file}");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("corpus file {path}: {e}"));
    let doc = parse_json(&text);
    let mut out = Vec::new();
    for inst in doc.get("instances").expect("instances").arr() {
        let q = inst.get("q").unwrap().vec();
        let n = q.len();
        let (p, _) = inst.get("P").unwrap().mat();
        let (g, m) = inst.get("G").unwrap().mat();
        let h = inst.get("h").unwrap().vec();
        let m_gen = inst
            .get("m_gen")
            .map(|v| v.num() as usize)
            .unwrap_or(m - 2 * n);
        let lb = inst
            .get("lb")
            .map(Json::vec)
            .unwrap_or_else(|| h[m_gen..m_gen + n].to_vec());
        let ub = inst
            .get("ub")
            .map(Json::vec)
            .unwrap_or_else(|| h[m_gen + n..].iter().map(|v| -v).collect());
        let (a_ls, r_ls) = inst.get("A_ls").map(Json::mat).unwrap_or_default();
        let b_ls = inst.get("b_ls").map(Json::vec).unwrap_or_default();
        let x_ref = inst.get("x_ref").unwrap().vec();
        out.push(Instance {
            n,
            m,
            m_gen,
            p,
            q,
            g,
            h,
            lb,
            ub,
            a_ls,
            b_ls,
            r_ls,
            x_ref,
        });
    }
    out
}

/// How an instance is handed to the solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Feed {
    /// Bounds as rows of G (as stored) instead of lb/ub.
    pub bounds_as_rows: bool,
    /// ½‖Ax − b‖² instead of P, q.
    pub least_squares: bool,
}

pub const FEEDS: [Feed; 4] = [
    Feed {
        bounds_as_rows: true,
        least_squares: false,
    },
    Feed {
        bounds_as_rows: false,
        least_squares: false,
    },
    Feed {
        bounds_as_rows: true,
        least_squares: true,
    },
    Feed {
        bounds_as_rows: false,
        least_squares: true,
    },
];

impl Instance {
    pub fn problem(&self, feed: Feed) -> fulcrum_dense_qp::Problem<'_> {
        let n = self.n;
        let mut prob = if feed.bounds_as_rows {
            fulcrum_dense_qp::Problem::new(n, self.m, &self.p, &self.q, &self.g, &self.h)
        } else {
            fulcrum_dense_qp::Problem::new(
                n,
                self.m_gen,
                &self.p,
                &self.q,
                &self.g[..self.m_gen * n],
                &self.h[..self.m_gen],
            )
            .with_bounds(&self.lb, &self.ub)
        };
        if feed.least_squares {
            prob = prob.with_least_squares(&self.a_ls, &self.b_ls, self.r_ls);
        }
        prob
    }

    /// Overwrite this instance's data with `src`'s in place (no allocation
    /// once the sizes match), e.g. to stage data in a hot buffer.
    pub fn fill(&mut self, src: &Instance, feed: Feed) {
        if feed.least_squares {
            self.a_ls.copy_from_slice(&src.a_ls);
            self.b_ls.copy_from_slice(&src.b_ls);
        } else {
            self.p.copy_from_slice(&src.p);
            self.q.copy_from_slice(&src.q);
        }
        self.g.copy_from_slice(&src.g);
        self.h.copy_from_slice(&src.h);
        self.lb.copy_from_slice(&src.lb);
        self.ub.copy_from_slice(&src.ub);
    }

    /// max|x − x_ref| / max|x_ref|
    pub fn rel_err(&self, x: &[f64]) -> f64 {
        let scale = self
            .x_ref
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()))
            .max(1e-300);
        x.iter()
            .zip(&self.x_ref)
            .fold(0.0f64, |a, (u, v)| a.max((u - v).abs()))
            / scale
    }
}

/// SplitMix64: a tiny deterministic PRNG, so the random tests need no crate
/// and every run sees the same problems.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn below(&mut self, k: usize) -> usize {
        (self.next_u64() % k as u64) as usize
    }
}

/// A small dense QP owned by the test, with everything in "rows" form too.
#[derive(Debug, Clone)]
pub struct OwnedQp {
    pub n: usize,
    pub m: usize,
    pub p: Vec<f64>,
    pub q: Vec<f64>,
    pub g: Vec<f64>,
    pub h: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
}

impl OwnedQp {
    pub fn problem(&self) -> fulcrum_dense_qp::Problem<'_> {
        fulcrum_dense_qp::Problem::new(self.n, self.m, &self.p, &self.q, &self.g, &self.h)
            .with_bounds(&self.lb, &self.ub)
    }

    /// All constraints (rows, then finite bounds) as (normal, rhs).
    pub fn all_rows(&self) -> Vec<(Vec<f64>, f64)> {
        let n = self.n;
        let mut rows: Vec<(Vec<f64>, f64)> = (0..self.m)
            .map(|i| (self.g[i * n..(i + 1) * n].to_vec(), self.h[i]))
            .collect();
        for j in 0..n {
            let mut e = vec![0.0; n];
            if let Some(&lo) = self.lb.get(j) {
                if lo.is_finite() {
                    e[j] = 1.0;
                    rows.push((e.clone(), lo));
                }
            }
            if let Some(&hi) = self.ub.get(j) {
                if hi.is_finite() {
                    e[j] = -1.0;
                    rows.push((e.clone(), -hi));
                }
            }
        }
        rows
    }

    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 0.0;
        for i in 0..n {
            f += self.q[i] * x[i];
            for j in 0..n {
                f += 0.5 * x[i] * self.p[i * n + j] * x[j];
            }
        }
        f
    }
}

/// Solve the square system `a` (k×k row-major) · z = `b` by Gaussian
/// elimination with partial pivoting; None if numerically singular.
pub fn gauss(mut a: Vec<f64>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let k = b.len();
    let scale = a.iter().fold(0.0f64, |s, v| s.max(v.abs())).max(1e-300);
    for c in 0..k {
        let p = (c..k).max_by(|&i, &j| a[i * k + c].abs().total_cmp(&a[j * k + c].abs()))?;
        if a[p * k + c].abs() <= 1e-11 * scale {
            return None;
        }
        for j in 0..k {
            a.swap(c * k + j, p * k + j);
        }
        b.swap(c, p);
        for i in c + 1..k {
            let f = a[i * k + c] / a[c * k + c];
            for j in c..k {
                a[i * k + j] -= f * a[c * k + j];
            }
            b[i] -= f * b[c];
        }
    }
    let mut z = vec![0.0; k];
    for i in (0..k).rev() {
        let mut s = b[i];
        for j in i + 1..k {
            s -= a[i * k + j] * z[j];
        }
        z[i] = s / a[i * k + i];
    }
    Some(z)
}

/// Reference optimum by brute force over working sets of size ≤ n: the
/// first set whose equality-constrained KKT point is primal feasible with
/// non-negative multipliers (for a strictly convex QP that point is the
/// unique optimum). None means no such set: the QP is infeasible.
pub fn brute_force(qp: &OwnedQp, tol: f64) -> Option<Vec<f64>> {
    let n = qp.n;
    let rows = qp.all_rows();
    let mt = rows.len();
    let mut subset: Vec<usize> = Vec::new();
    fn rec(
        start: usize,
        subset: &mut Vec<usize>,
        qp: &OwnedQp,
        rows: &[(Vec<f64>, f64)],
        tol: f64,
    ) -> Option<Vec<f64>> {
        if let Some(x) = try_set(subset, qp, rows, tol) {
            return Some(x);
        }
        if subset.len() == qp.n {
            return None;
        }
        for k in start..rows.len() {
            subset.push(k);
            let r = rec(k + 1, subset, qp, rows, tol);
            subset.pop();
            if r.is_some() {
                return r;
            }
        }
        None
    }
    fn try_set(s: &[usize], qp: &OwnedQp, rows: &[(Vec<f64>, f64)], tol: f64) -> Option<Vec<f64>> {
        let n = qp.n;
        let k = n + s.len();
        // [P  −N; Nᵀ 0] [x; u] = [−q; b]
        let mut a = vec![0.0; k * k];
        let mut b = vec![0.0; k];
        for i in 0..n {
            for j in 0..n {
                a[i * k + j] = qp.p[i * n + j];
            }
            b[i] = -qp.q[i];
        }
        for (c, &r) in s.iter().enumerate() {
            for i in 0..n {
                a[i * k + n + c] = -rows[r].0[i];
                a[(n + c) * k + i] = rows[r].0[i];
            }
            b[n + c] = rows[r].1;
        }
        let z = gauss(a, b)?;
        let (x, u) = z.split_at(n);
        let xs = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        if u.iter()
            .any(|&v| v < -tol * (1.0 + u.iter().fold(0.0f64, |a, w| a.max(w.abs()))))
        {
            return None;
        }
        for (nr, br) in rows {
            let s: f64 = nr.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - br;
            let scale = nr.iter().fold(0.0f64, |a, v| a.max(v.abs())) * xs + br.abs();
            if s < -tol * scale.max(1.0) {
                return None;
            }
        }
        Some(x.to_vec())
    }
    let _ = (n, mt);
    rec(0, &mut subset, qp, &rows, tol)
}

/// Independent KKT check of a solver answer: primal feasibility, u ≥ 0,
/// complementarity and stationarity, from the solver's reported active set.
/// Returns the largest relative residual found.
pub fn kkt_residual(
    qp: &OwnedQp,
    x: &[f64],
    active: &[(fulcrum_dense_qp::Constraint, f64)],
) -> f64 {
    use fulcrum_dense_qp::Constraint;
    let n = qp.n;
    let xs = x.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let mut worst = 0.0f64;
    for (nr, br) in qp.all_rows() {
        let s: f64 = nr.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - br;
        let scale = nr.iter().fold(0.0f64, |a, v| a.max(v.abs())) * xs + br.abs();
        worst = worst.max((-s).max(0.0) / scale.max(1e-300));
    }
    let mut grad: Vec<f64> = (0..n)
        .map(|i| qp.q[i] + (0..n).map(|j| qp.p[i * n + j] * x[j]).sum::<f64>())
        .collect();
    let gscale = grad.iter().fold(1e-300f64, |a, v| a.max(v.abs()))
        + qp.q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for &(c, u) in active {
        assert!(u >= 0.0, "negative multiplier {u} on {c}");
        let (normal, rhs): (Vec<f64>, f64) = match c {
            Constraint::Row(i) => (qp.g[i * n..(i + 1) * n].to_vec(), qp.h[i]),
            Constraint::Lower(j) => {
                let mut e = vec![0.0; n];
                e[j] = 1.0;
                (e, qp.lb[j])
            }
            Constraint::Upper(j) => {
                let mut e = vec![0.0; n];
                e[j] = -1.0;
                (e, -qp.ub[j])
            }
        };
        let s: f64 = normal.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - rhs;
        let scale = normal.iter().fold(0.0f64, |a, v| a.max(v.abs())) * xs + rhs.abs();
        worst = worst.max(s.abs() / scale.max(1e-300));
        for i in 0..n {
            grad[i] -= u * normal[i];
        }
    }
    let stat = grad.iter().fold(0.0f64, |a, v| a.max(v.abs())) / gscale.max(1.0);
    worst.max(stat)
}

/// Random strictly convex QP: P = MᵀM + δI, rows through a random interior
/// point with random slack (some exactly zero, i.e. degenerate), bounds on
/// some variables.
pub fn random_qp(rng: &mut Rng, n: usize, m: usize, with_bounds: bool) -> OwnedQp {
    let mut mm = vec![0.0; n * n];
    for v in mm.iter_mut() {
        *v = rng.uniform(-1.0, 1.0);
    }
    let mut p = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            p[i * n + j] = (0..n).map(|k| mm[k * n + i] * mm[k * n + j]).sum::<f64>();
        }
        p[i * n + i] += 0.1;
    }
    let q: Vec<f64> = (0..n).map(|_| rng.uniform(-3.0, 3.0)).collect();
    let xf: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let mut g = vec![0.0; m * n];
    let mut h = vec![0.0; m];
    for i in 0..m {
        for j in 0..n {
            g[i * n + j] = rng.uniform(-1.0, 1.0);
        }
        let gx: f64 = (0..n).map(|j| g[i * n + j] * xf[j]).sum();
        let slack = if rng.below(4) == 0 {
            0.0
        } else {
            rng.uniform(0.0, 1.0)
        };
        h[i] = gx - slack;
    }
    let (lb, ub) = if with_bounds {
        let lb = (0..n)
            .map(|j| {
                if rng.below(3) == 0 {
                    f64::NEG_INFINITY
                } else {
                    xf[j] - rng.uniform(0.0, 1.0)
                }
            })
            .collect();
        let ub = (0..n)
            .map(|j| {
                if rng.below(3) == 0 {
                    f64::INFINITY
                } else {
                    xf[j] + rng.uniform(0.0, 1.0)
                }
            })
            .collect();
        (lb, ub)
    } else {
        (Vec::new(), Vec::new())
    };
    OwnedQp {
        n,
        m,
        p,
        q,
        g,
        h,
        lb,
        ub,
    }
}

pub fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let s = b.iter().fold(1e-300f64, |s, v| s.max(v.abs())).max(1.0);
    a.iter()
        .zip(b)
        .fold(0.0f64, |d, (x, y)| d.max((x - y).abs()))
        / s
}
