//! What Fulcrum's benchmarks share: where the workspace build put the plugins, scenes made
//! live with those plugins, a kinematic simulation that ticks a scene along its own
//! trajectory (as `fulcrum run` does without a backend), the QP corpus, and small
//! statistics.
//!
//! The benchmarks load the plugin libraries from the build folder: the parent of the
//! `deps` folder a bench executable runs from (`target/release` for `cargo bench`), so
//! `cargo build --release --workspace` must have run first (`cargo bench` builds only the
//! bench crate and its Rust dependencies, not the plugin `cdylib`s).

use std::path::{Path, PathBuf};
use std::time::Instant;

use fulcrum_core::qpfile::{self, Instance};
use fulcrum_core::{SolveStatus, TickOutcome};
use fulcrum_host::assemble::{build, Built};
use fulcrum_host::{Registry, Scene};
use nalgebra::DVector;

/// The build folder holding the plugin libraries (`target/<profile>`): the parent of the
/// `deps` (or `examples`) folder the running executable is in.
pub fn build_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let dir = exe.parent().expect("exe folder");
    let dir = if dir
        .file_name()
        .is_some_and(|n| n == "deps" || n == "examples")
    {
        dir.parent().expect("profile folder")
    } else {
        dir
    };
    dir.to_path_buf()
}

/// The repository root (two folders above this crate).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("repo root")
}

/// A scene file of the repository, e.g. `tasks/suture_slu.toml`.
pub fn scene_path(rel: &str) -> PathBuf {
    repo_root().join(rel)
}

/// The QP corpus folder: `$FULCRUM_QP_CORPUS`, else the repository's `tests/qp-corpus`
/// repository.
pub fn corpus_dir() -> PathBuf {
    std::env::var_os("FULCRUM_QP_CORPUS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("tests/qp-corpus"))
}

/// Reads one corpus file (`slu_instances.json`, `rigid_instances.json`).
pub fn corpus(file: &str) -> Result<Vec<Instance>, String> {
    let path = corpus_dir().join(file);
    qpfile::read(&path)
        .map(|(_, v)| v)
        .map_err(|e| format!("{e} (set FULCRUM_QP_CORPUS to the corpus folder)"))
}

/// Loads and builds a scene with the plugins of this build; `solver` overrides the
/// scene's `[optimizer] solver` (`dense`, `clarabel`, `auto`).
pub fn load(path: &Path, solver: Option<&str>) -> Result<Built, String> {
    let dir = build_dir();
    let probe = dir.join(format!(
        "{}fulcrum_plugin_suture{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ));
    if !probe.is_file() {
        return Err(format!(
            "no plugins in {} (looked for {}): run `cargo build --release --workspace` first",
            dir.display(),
            probe.display()
        ));
    }
    let mut scene = Scene::load(path).map_err(|e| e.to_string())?;
    scene.plugin_path.push(dir);
    if let Some(s) = solver {
        scene.optimizer.solver.0 = s.to_string();
    }
    let mut reg = Registry::new();
    build(&scene, &mut reg).map_err(|e| e.to_string())
}

/// A scene ticked along its own kinematic trajectory: `s ← s + ṡ ΔT` after every tick.
/// After the scene's duration it starts over from the start state (so a benchmark can run
/// any number of ticks without leaving the scene's motion).
pub struct Sim {
    /// The live scene.
    pub built: Built,
    /// Current state.
    pub q: Vec<f64>,
    sdot: DVector<f64>,
    k: u64,
    n_ticks: u64,
    dt: f64,
    /// Ticks whose solve did not succeed.
    pub failed: u64,
    /// The first failure's detail.
    pub first_failure: Option<String>,
}

impl Sim {
    /// Loads `path` (see [`load`]) and starts it.
    pub fn new(path: &Path, solver: Option<&str>) -> Result<Sim, String> {
        let built = load(path, solver)?;
        let dt = built.optimizer.dt;
        let n_ticks = ((built.optimizer.duration / dt).round() as u64).max(1);
        let n = built.start.len();
        let mut sim = Sim {
            q: built.start.clone(),
            built,
            sdot: DVector::zeros(n),
            k: 0,
            n_ticks,
            dt,
            failed: 0,
            first_failure: None,
        };
        sim.restart()?;
        Ok(sim)
    }

    /// Back to the start state; the tasks latch their references again.
    pub fn restart(&mut self) -> Result<(), String> {
        self.q.copy_from_slice(&self.built.start);
        self.k = 0;
        self.built
            .controller
            .start(&self.q)
            .map_err(|e| e.to_string())
    }

    /// Ticks in the scene's duration.
    pub fn ticks_per_run(&self) -> u64 {
        self.n_ticks
    }

    /// Constraint rows per tick.
    pub fn rows(&self) -> usize {
        self.built.controller.rows_per_tick()
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.q.len()
    }

    /// One optimizer tick and one integration step.
    pub fn step(&mut self) -> TickOutcome {
        if self.k >= self.n_ticks {
            self.restart().expect("restart");
        }
        let o = self
            .built
            .controller
            .tick(&self.q, self.k as f64 * self.dt, self.k, &mut self.sdot)
            .expect("tick");
        if o.status != SolveStatus::Solved {
            self.failed += 1;
            if self.first_failure.is_none() {
                self.first_failure = Some(format!("tick {}: {}", self.k, o.detail));
            }
        }
        for (qi, v) in self.q.iter_mut().zip(self.sdot.iter()) {
            *qi += v * self.dt;
        }
        self.k += 1;
        o
    }
}

/// Median and p99 of one quantity, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stat {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
}

/// The `p` quantile (0..1) of `v` (sorted in place), nearest rank.
pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Median and p99 of `v`.
pub fn stat(v: &mut [f64]) -> Stat {
    Stat {
        median: percentile(v, 0.5),
        p99: percentile(v, 0.99),
    }
}

/// Per-tick figures of a scene: the parts from [`TickOutcome`] and the whole tick timed
/// around `Controller::tick`, µs.
#[derive(Clone, Debug, Default)]
pub struct Breakdown {
    /// Ticks measured.
    pub ticks: usize,
    /// DoF of the chain.
    pub dof: usize,
    /// Constraint rows per tick.
    pub rows: usize,
    /// Chain evaluation and tick buffers.
    pub kinematics: Stat,
    /// Task updates and QP assembly.
    pub assembly: Stat,
    /// Solver calls.
    pub solve: Stat,
    /// The whole tick (includes the row check and the clock reads).
    pub tick: Stat,
    /// Ticks whose solve failed.
    pub failed: u64,
    /// The first failure.
    pub first_failure: Option<String>,
}

/// Ticks `sim` `warmup` times untimed, then `ticks` times timed.
pub fn breakdown(sim: &mut Sim, warmup: usize, ticks: usize) -> Breakdown {
    for _ in 0..warmup {
        sim.step();
    }
    let (failed0, mut kin, mut asm, mut sol, mut tot) = (
        sim.failed,
        Vec::with_capacity(ticks),
        Vec::with_capacity(ticks),
        Vec::with_capacity(ticks),
        Vec::with_capacity(ticks),
    );
    for _ in 0..ticks {
        let t0 = Instant::now();
        let o = sim.step();
        tot.push(t0.elapsed().as_secs_f64() * 1e6);
        kin.push(o.kinematics_us);
        asm.push(o.assembly_us);
        sol.push(o.solve_us);
    }
    Breakdown {
        ticks,
        dof: sim.dof(),
        rows: sim.rows(),
        kinematics: stat(&mut kin),
        assembly: stat(&mut asm),
        solve: stat(&mut sol),
        tick: stat(&mut tot),
        failed: sim.failed - failed0,
        first_failure: sim.first_failure.clone(),
    }
}

/// Prints a table header for [`print_row`].
pub fn print_header(title: &str) {
    println!("{title}: per-tick µs, median / p99");
    println!(
        "  {:<28} {:>4} {:>5} {:>15} {:>15} {:>15} {:>15} {:>6}",
        "scene", "dof", "rows", "kinematics", "assembly", "solve", "tick", "failed"
    );
}

/// Prints one [`Breakdown`] as a table row.
pub fn print_row(name: &str, b: &Breakdown) {
    let c = |s: &Stat| format!("{:>6.2} / {:>6.2}", s.median, s.p99);
    println!(
        "  {:<28} {:>4} {:>5} {:>15} {:>15} {:>15} {:>15} {:>6}",
        name,
        b.dof,
        b.rows,
        c(&b.kinematics),
        c(&b.assembly),
        c(&b.solve),
        c(&b.tick),
        b.failed
    );
    if let Some(f) = &b.first_failure {
        if b.failed > 0 {
            println!("    first failure: {f}");
        }
    }
}

/// Least-squares fit of `y = a·x^k` on a log-log scale: `(a, k)`.
pub fn power_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = lx.iter().map(|a| (a - mx) * (a - mx)).sum();
    let k = sxy / sxx;
    ((my - k * mx).exp(), k)
}

/// Least-squares line `y = a + b·x`: `(a, b)`.
pub fn linear_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let b = sxy / sxx;
    (my - b * mx, b)
}
