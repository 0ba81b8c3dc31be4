//! The engine end to end, from the CLI and TOML scenes: the paper's suturing runs
//! (Fig. 7 with the SLU, Fig. 8 with the rigid tool), the independent row check, units,
//! plots, QP dumps that reproduce the reference corpus, strict priorities.

use std::path::{Path, PathBuf};
use std::process::Command;

use fulcrum_tests::{csv_column as column, fulcrum_bin, repo_root, temp_dir};
use serde_json::Value;

fn run_scene(scene: &Path, name: &str, extra: &[&str]) -> (PathBuf, Value) {
    let out = temp_dir(name);
    let summary = serde_json::from_str(&fulcrum_tests::run_scene(scene, &out, extra)).unwrap();
    (out, summary)
}

/// A run whose QPs were dumped (`--dump-qp`), and the dump read back.
struct Dumped {
    summary: Value,
    path: PathBuf,
    meta: Value,
    instances: Vec<fulcrum_core::qpfile::Instance>,
}

/// `scene` (relative to the repository) run with `extra`, its QPs of `ticks` dumped.
fn run_dumping(scene: &str, name: &str, ticks: &str, extra: &[&str]) -> Dumped {
    let path = temp_dir(&format!("{name}_dump")).join("qps.json");
    let dump_arg = path.to_str().unwrap();
    let mut args = extra.to_vec();
    args.extend(["--dump-qp", dump_arg, "--ticks", ticks]);
    let (_, summary) = run_scene(&repo_root().join(scene), name, &args);
    let (meta, instances) = fulcrum_core::qpfile::read(&path).unwrap_or_else(|e| panic!("{e}"));
    Dumped {
        summary,
        path,
        meta,
        instances,
    }
}

fn excursion(s: &Value, j: &str) -> f64 {
    s["joint_excursion"][j].as_f64().unwrap()
}

/// Every tolerance below is this many times the figure docs/engine.md ("Results") gives
/// for it (issue 21 item 9: a test asserts what the docs claim, with a stated margin).
/// The runs are deterministic; the margin is for a change of rounding, not of behaviour.
const MARGIN: f64 = 10.0;

/// `measured ≤ MARGIN · documented`, printing both.
fn within(what: &str, measured: f64, documented: f64) {
    println!("{what}: {measured:e} (docs/engine.md: {documented:e})");
    assert!(
        measured <= MARGIN * documented,
        "{what}: {measured:e}, more than {MARGIN} × the documented {documented:e}"
    );
}

/// Fig. 7's figures per solver as docs/engine.md gives them: the largest drift, m; the
/// error of the 90° rotation, and of θ6's and δ's 90°, deg; the largest excursion of the
/// joints that should not move, m and rad.
struct Fig7 {
    drift: f64,
    rotation_deg: f64,
    joints_deg: f64,
    still_m: f64,
    still_rad: f64,
}

const FIG7_DENSE: Fig7 = Fig7 {
    drift: 1.4e-15,
    rotation_deg: 2.8e-10,
    joints_deg: 1.2e-8,
    still_m: 1.8e-11,
    still_rad: 1.4e-10,
};

const FIG7_CLARABEL: Fig7 = Fig7 {
    drift: 3.7e-15,
    rotation_deg: 2.9e-10,
    joints_deg: 3.6e-8,
    still_m: 5.5e-11,
    still_rad: 4.4e-10,
};

/// The independent row check of a run: no tick refused, and its largest scaled violation
/// within [`MARGIN`] of the documented figure (negative: every row held with room).
fn row_check(s: &Value, what: &str, documented: f64) {
    let rc = &s["row_check"];
    assert_eq!(rc["ticks_refused"], 0, "{what}: {rc}");
    let v = rc["max_scaled_violation"].as_f64().unwrap();
    println!("{what}: row check's largest scaled violation {v:e} (docs/engine.md: {documented:e})");
    if documented < 0.0 {
        assert!(
            v <= documented / MARGIN,
            "{what}: {v:e}, documented {documented:e}"
        );
    } else {
        assert!(
            v <= MARGIN * documented,
            "{what}: {v:e}, documented {documented:e}"
        );
    }
}

#[test]
fn suture_slu_reproduces_fig_7_with_the_dense_solver() {
    suture_slu_fig_7("dense");
}

#[test]
fn suture_slu_reproduces_fig_7_with_clarabel() {
    suture_slu_fig_7("clarabel");
}

fn suture_slu_fig_7(solver: &str) {
    let fig = if solver == "dense" {
        FIG7_DENSE
    } else {
        FIG7_CLARABEL
    };
    let (out, s) = run_scene(
        &repo_root().join("tasks/suture_slu.toml"),
        &format!("slu_{solver}"),
        &["--solver", solver],
    );
    assert_eq!(s["solver"], solver);
    assert_eq!(s["ticks"], 9000);
    assert_eq!(s["rows_per_tick"], 86);
    assert_eq!(s["status_counts"]["solved"], 9000, "{}", s["status_counts"]);
    // The paper: the centre stays within 1e-9 mm; here within a few 1e-15 m.
    within(
        &format!("{solver}: drift, m"),
        s["max_drift_m"].as_f64().unwrap(),
        fig.drift,
    );
    // 90° about the suture axis.
    let rot = s["rotation_rad"].as_f64().unwrap().to_degrees();
    within(
        &format!("{solver}: rotation − 90°, deg"),
        (rot - 90.0).abs(),
        fig.rotation_deg,
    );
    for j in ["theta6", "delta"] {
        let e = excursion(&s, j).to_degrees();
        within(
            &format!("{solver}: {j} − 90°, deg"),
            (e - 90.0).abs(),
            fig.joints_deg,
        );
    }
    for j in ["d1", "d2", "d3", "theta4", "theta5", "theta_l"] {
        let (limit, unit) = if j.starts_with('d') {
            (fig.still_m, "m")
        } else {
            (fig.still_rad, "rad")
        };
        within(
            &format!("{solver}: {j} moved, {unit}"),
            excursion(&s, j),
            limit,
        );
    }
    // The independent check: every tick's answer satisfies every row, with room.
    row_check(&s, solver, -3.0e-4);
    for f in [
        "trajectory.csv",
        "joints.png",
        "joints.svg",
        "drift.png",
        "drift.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("t,d1,d2,d3,theta4,theta5,theta6,theta_l,delta,gx,gy,gz,drift_x,drift_y,drift_z,drift,active_rows,status"), "{header}");
    assert_eq!(csv.lines().count(), 9002);
    let png = std::fs::read(out.join("joints.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn the_same_scene_in_mm_and_in_m_gives_the_same_motion() {
    let (_, a) = run_scene(
        &repo_root().join("tasks/suture_slu.toml"),
        "mm",
        &["--duration", "10s", "--no-plots"],
    );
    let (_, b) = run_scene(
        &repo_root().join("tests/scenes/suture_slu_si.toml"),
        "si",
        &["--duration", "10s", "--no-plots"],
    );
    let qa: Vec<f64> = a["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let qb: Vec<f64> = b["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // To the bit (docs/engine.md: "the same motion"; measured 0 difference): the scene's
    // units are converted to SI once, at load, into the same doubles.
    for (i, (x, y)) in qa.iter().zip(&qb).enumerate() {
        assert_eq!(x.to_bits(), y.to_bits(), "joint {i}: {x} vs {y}");
    }
    assert_eq!(a["rows_per_tick"], b["rows_per_tick"]);
}

/// Our run's QPs at ticks 1000..1200, dumped with `--dump-qp`, against the reference
/// corpus of the same scene (`tests/qp-corpus/`, in mm and rad): the same states, the same
/// QP data up to the change of units, and the same answers.
///
/// Units: with D = diag(1e-3 for prismatic joints, 1 for angles), ṡ_SI = D ṡ_mm. The
/// weighted objective rows have the same values in both (W·r is unit-free), so
/// P_SI = D⁻¹ P_mm D⁻¹ and q_SI = D⁻¹ q_mm; the general rows are linear velocities (mm/s vs
/// m/s), so G_SI = 10⁻³ G_mm D⁻¹ and h_SI = 10⁻³ h_mm; bounds lb_SI = D lb_mm.
/// How far our run's QPs are from the corpus, as docs/engine.md gives it per scene and
/// solver: the state (SI), P and G (relative), the answer (relative).
struct CorpusFigures {
    s: f64,
    p: f64,
    g: f64,
    x: f64,
}

fn reproduces_corpus(scene: &str, corpus: &str, name: &str, solver: &str, fig: CorpusFigures) {
    let corpus = repo_root().join("tests/qp-corpus").join(corpus);
    assert!(
        corpus.is_file(),
        "{} is missing from the repository",
        corpus.display()
    );
    let Dumped {
        summary,
        instances: ours,
        ..
    } = run_dumping(
        scene,
        name,
        "1000..1200",
        &["--duration", "12s", "--no-plots", "--solver", solver],
    );
    assert_eq!(
        summary["status_counts"]["solved"], 1200,
        "{}",
        summary["status_counts"]
    );
    let (_, refs) = fulcrum_core::qpfile::read(&corpus).unwrap();
    assert_eq!(ours.len(), 200);
    assert_eq!(refs.len(), 200);
    let joints = ["d1", "d2", "d3"];
    let n = ours[0].qp.n();
    let d: Vec<f64> = (0..n)
        .map(|i| if i < joints.len() { 1e-3 } else { 1.0 })
        .collect();
    let (mut worst_x, mut worst_p, mut worst_g, mut worst_s) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (k, (o, r)) in ours.iter().zip(&refs).enumerate() {
        assert_eq!(o.qp.m(), r.qp.m(), "instance {k}: general rows");
        // State.
        let so: Vec<f64> = o.extra["s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let sr: Vec<f64> = r.extra["s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for i in 0..n {
            worst_s = worst_s.max((so[i] - d[i] * sr[i]).abs());
        }
        // QP data.
        let pmax = r.qp.p.amax();
        for i in 0..n {
            for j in 0..n {
                let e = (o.qp.p[(i, j)] - r.qp.p[(i, j)] / (d[i] * d[j])).abs();
                worst_p = worst_p.max(e * d[i] * d[j] / pmax);
            }
        }
        for i in 0..o.qp.m() {
            let gmax = r.qp.g.row(i).amax().max(1e-300);
            for j in 0..n {
                let e =
                    (o.qp.g[(i, j)] - 1e-3 * r.qp.g[(i, j)] / d[j]).abs() * d[j] / (1e-3 * gmax);
                worst_g = worst_g.max(e);
            }
        }
        // Answer.
        let x = o.x.as_ref().expect("answer");
        let xr: Vec<f64> = r
            .x_ref
            .as_ref()
            .unwrap()
            .iter()
            .zip(&d)
            .map(|(v, di)| v * di)
            .collect();
        worst_x = worst_x.max(fulcrum_core::qpfile::relative_error(x, &xr));
    }
    within(&format!("{name}: worst |Δs| (SI)"), worst_s, fig.s);
    within(&format!("{name}: P, relative"), worst_p, fig.p);
    within(&format!("{name}: G, relative"), worst_g, fig.g);
    within(&format!("{name}: x, relative"), worst_x, fig.x);
}

#[test]
fn slu_run_reproduces_the_reference_corpus() {
    reproduces_corpus(
        "tasks/suture_slu.toml",
        "slu_instances.json",
        "corpus_slu_dense",
        "dense",
        CorpusFigures {
            s: 2.5e-12,
            p: 2.5e-13,
            g: 1.3e-11,
            x: 4.4e-11,
        },
    );
    reproduces_corpus(
        "tasks/suture_slu.toml",
        "slu_instances.json",
        "corpus_slu_clarabel",
        "clarabel",
        CorpusFigures {
            s: 2.2e-11,
            p: 2.2e-12,
            g: 1.2e-10,
            x: 1.1e-10,
        },
    );
}

#[test]
fn conflicting_fixtures_are_reported_infeasible_the_joints_hold_and_the_run_faults() {
    // Infeasible on every tick: the joints hold, and the third failure in a row
    // (`[servo] qp_failures_to_fault`, default 3) is a FAULT (reliability row 8), over the
    // ideal backend as over any other: exit code 3.
    let out = temp_dir("conflict");
    let (text, stdout) = fulcrum_tests::run_scene_exiting(
        &repo_root().join("tests/scenes/conflicting_fixtures.toml"),
        &out,
        &["--no-plots"],
        3,
    );
    let s: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["ticks"], 10);
    assert_eq!(s["ended"], "fault", "{stdout}");
    assert_eq!(s["ticks_run"], 3, "{stdout}");
    assert_eq!(
        s["status_counts"]["infeasible"], 3,
        "{}",
        s["status_counts"]
    );
    assert!(
        s["ended_reason"]
            .as_str()
            .is_some_and(|r| r.contains("the QP failed 3 ticks in a row")),
        "{}",
        s["ended_reason"]
    );
    let first = &s["first_failure"];
    assert_eq!(first["tick"], 0, "{first}");
    assert_eq!(first["status"], "infeasible", "{first}");
    assert!(
        first["detail"]
            .as_str()
            .is_some_and(|d| d.contains("PrimalInfeasible")),
        "{first}"
    );
    // The conflict is named: exactly the two fixtures, not min_motion.
    assert_eq!(
        first["conflicting_tasks"],
        serde_json::json!(["beyond_20mm", "below_10mm"]),
        "{first}"
    );
    for (j, e) in s["joint_excursion"].as_object().unwrap() {
        assert_eq!(
            e.as_f64().unwrap(),
            0.0,
            "{j} moved although every solve failed"
        );
    }
    // The three ticks, the one that raised the FAULT too, are in the trajectory.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(
        csv.lines()
            .filter(|l| l.ends_with(",infeasible") || l.contains(",infeasible,"))
            .count(),
        3
    );
}

#[test]
fn the_channel_scene_makes_its_fixtures_bind() {
    let (out, s) = run_scene(
        &repo_root().join("tasks/channel_slu.toml"),
        "channel",
        &["--no-plots"],
    );
    let ticks = s["ticks"].as_u64().unwrap();
    assert_eq!(
        s["status_counts"]["solved"].as_u64(),
        Some(ticks),
        "{}",
        s["status_counts"]
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    // docs/engine.md: the throat is active on 903 of 1500 ticks, the sphere on 461 (a
    // count of ticks: ±2 % for a change of rounding at the edge of |d| < 1 µm); neither is
    // crossed (closest 2.0·10⁻¹⁵ m and 6.1·10⁻⁹ m; 10⁻¹⁴ m allowed, ten times the first:
    // rounding of a distance at the 0.1 m scale of the scene, not a crossing).
    for (fixture, ticks_bound) in [("throat.min_distance", 903), ("lump.min_distance", 461)] {
        let d = column(&csv, fixture);
        let bound = d.iter().filter(|v| v.abs() < 1e-6).count();
        let worst = d.iter().copied().fold(f64::INFINITY, f64::min);
        println!("{fixture}: active (|d| < 1 µm) on {bound} ticks (docs: {ticks_bound}), min {worst:e} m");
        assert!(
            bound.abs_diff(ticks_bound) * 50 <= ticks_bound,
            "{fixture} bound on {bound} ticks, the docs say {ticks_bound}"
        );
        assert!(worst >= -1e-14, "{fixture} crossed by {worst} m");
    }
    // The SLU does the reaching the shaft may not: it bends 34.92° (docs/engine.md; to
    // 0.05°, ten times the last digit's rounding), the shaft barely moves.
    let theta_l = s["joint_excursion"]["theta_l"]
        .as_f64()
        .unwrap()
        .to_degrees();
    println!("channel: theta_l bends {theta_l}°");
    assert!((theta_l - 34.92).abs() <= 0.05, "theta_l bent {theta_l}°");
}

#[test]
fn rigid_run_reproduces_the_reference_corpus() {
    reproduces_corpus(
        "tasks/suture_rigid.toml",
        "rigid_instances.json",
        "corpus_rigid_dense",
        "dense",
        CorpusFigures {
            s: 3.2e-13,
            p: 8.1e-14,
            g: 2.5e-12,
            x: 1.2e-11,
        },
    );
    reproduces_corpus(
        "tasks/suture_rigid.toml",
        "rigid_instances.json",
        "corpus_rigid_clarabel",
        "clarabel",
        CorpusFigures {
            s: 6.6e-13,
            p: 1.7e-13,
            g: 5.1e-12,
            x: 2.5e-11,
        },
    );
}

#[test]
fn suture_rigid_reproduces_fig_8_with_facets_and_with_the_cone() {
    let eps = 1e-7;
    let mut drift = 0.0;
    for solver in ["dense", "clarabel"] {
        let (_, s) = run_scene(
            &repo_root().join("tasks/suture_rigid.toml"),
            &format!("rigid_{solver}"),
            &["--no-plots", "--solver", solver],
        );
        assert_eq!(s["solver"], solver);
        fig_8(&s, eps);
        drift = s["max_drift_m"].as_f64().unwrap();
    }
    // The same scene with the exact cone (clarabel, since the dense solver takes no cones):
    // the drift holds ε up to the linearization error of one tick.
    cone_run(drift, eps);
}

fn fig_8(s: &Value, eps: f64) {
    assert_eq!(s["rows_per_tick"], 76);
    assert_eq!(s["status_counts"]["solved"], 9000, "{}", s["status_counts"]);
    let solver = s["solver"].as_str().unwrap();
    // The LARS must move a lot (Fig. 8): the excursions docs/engine.md gives (both solvers
    // agree to 10⁻⁸), to 0.05 mm or 0.05° (ten times the rounding of their last digit).
    for (j, mm_or_deg) in [
        ("d1", 59.95),
        ("d2", 87.46),
        ("d3", 59.96),
        ("theta4", 43.47),
        ("theta5", 44.98),
        ("theta6", 89.04),
    ] {
        let e = if j.starts_with('d') {
            excursion(s, j) * 1e3
        } else {
            excursion(s, j).to_degrees()
        };
        println!("{solver}: {j} moved {e} (docs/engine.md: {mm_or_deg})");
        assert!(
            (e - mm_or_deg).abs() <= 0.05,
            "{solver}: {j} moved {e}, docs/engine.md says {mm_or_deg}"
        );
    }
    // The facet polytope overshoots the sphere: ε/cos(π/8) = 1.0824 ε plus one tick's
    // linearization error; measured 1.0918 ε (to 5·10⁻⁴ ε, ten times its last digit's
    // rounding).
    let drift = s["max_drift_m"].as_f64().unwrap() / eps;
    assert!(
        (drift - 1.0918).abs() <= 5e-4,
        "{solver}, facets: drift {drift} ε, docs/engine.md says 1.0918 ε"
    );
    row_check(
        s,
        &format!("rigid, {solver}"),
        if solver == "dense" { 3.6e-11 } else { 4.7e-12 },
    );
}

fn cone_run(drift: f64, eps: f64) {
    let text = std::fs::read_to_string(repo_root().join("tasks/suture_rigid.toml"))
        .unwrap()
        .replace("sphere = \"facets\"", "sphere = \"cone\"");
    let dir = temp_dir("rigid_cone_scene");
    let scene = dir.join("suture_rigid_cone.toml");
    std::fs::write(&scene, text).unwrap();
    let (out, c) = run_scene(&scene, "rigid_cone", &["--no-plots"]);
    assert_eq!(c["rows_per_tick"], 16);
    assert_eq!(c["status_counts"]["solved"], 9000, "{}", c["status_counts"]);
    let drift_c = c["max_drift_m"].as_f64().unwrap();
    // The bound is re-imposed on the accumulated drift each tick, so the drift can exceed
    // ε by at most one tick's linearization error, which the suture task measures.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let lin = column(&csv, "suture.linearization_error")
        .into_iter()
        .fold(0.0, f64::max);
    println!(
        "rigid: drift with facets {drift:e} m ({:.4} ε), with the cone {drift_c:e} m ({:.6} ε); \
         largest one-tick linearization error {lin:e} m",
        drift / eps,
        drift_c / eps
    );
    // docs/engine.md: 1.35·10⁻⁹ m and 1.0135 ε (to ten times their last digit's rounding).
    assert!(
        (lin - 1.35e-9).abs() <= 5e-11,
        "linearization error {lin}, docs/engine.md says 1.35e-9 m"
    );
    assert!(
        drift_c <= eps + lin + 1e-15,
        "cone: drift {drift_c} > ε + {lin}"
    );
    assert!(
        (drift_c / eps - 1.0135).abs() <= 5e-4,
        "cone: drift {} ε, docs/engine.md says 1.0135 ε",
        drift_c / eps
    );
}

#[test]
fn dumped_qps_replay_with_fulcrum_qp() {
    let Dumped {
        summary: s,
        path: dump,
        meta,
        instances: inst,
    } = run_dumping(
        "tasks/suture_rigid.toml",
        "replay",
        "120..140",
        &["--duration", "2s", "--no-plots"],
    );
    assert_eq!(s["status_counts"]["solved"], 200);
    assert_eq!(inst.len(), 20);
    assert!(meta["units"].as_str().unwrap().contains("SI"));
    assert_eq!(inst[0].extra["tick"], 120);
    let o = Command::new(fulcrum_bin())
        .arg("qp")
        .arg(&dump)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["solver"], "clarabel");
    let list = v["instances"].as_array().unwrap();
    assert_eq!(list.len(), 20);
    let mut worst = 0.0f64;
    for (k, (r, i)) in list.iter().zip(&inst).enumerate() {
        assert_eq!(r["status"], "solved");
        assert!(r["solve_us"].as_f64().unwrap() > 0.0);
        let x: Vec<f64> = r["x"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // Replayed with clarabel against the run's dense answers: docs/engine.md gives
        // the worst, 1.3·10⁻¹¹ relative.
        let e = fulcrum_core::qpfile::relative_error(&x, i.x.as_ref().unwrap());
        worst = worst.max(e);
        assert!(
            e <= MARGIN * 1.3e-11,
            "instance {k}: replay differs from the run's answer by {e:e}"
        );
    }
    println!("replay with clarabel: worst relative difference {worst:e} (docs/engine.md: 1.3e-11)");
}

/// A priority level below the first is dumped with the point its elimination starts from
/// (`held_point`, the level above's answer at that tick; docs/qp-format.md), so that
/// `fulcrum qp` solves it as the run did: without it the file's level started from zeros,
/// and a finding of the harness did not reproduce from its own file (docs/dense-qp.md,
/// "Open findings", `channel_slu-mixed-s1-i2019-t1-t2-l1`). The dump keeps the tick's
/// answer only, so the point is judged by what it must be: one that meets every held
/// band at its centre (the level above met its own rows there), not zeros.
#[test]
fn a_dumped_held_level_carries_the_answer_above_it() {
    let Dumped {
        summary: s,
        instances: inst,
        ..
    } = run_dumping(
        "tasks/bench/levels_3_dense.toml",
        "dump_held_point",
        "20..23",
        &["--duration", "0.5s", "--no-plots"],
    );
    assert_eq!(s["status_counts"]["solved"], 50, "{s}");
    let mut held = 0;
    for i in inst.iter().filter(|i| i.extra["level"] != 0) {
        let qp = &i.qp;
        let (m, pairs) = (qp.m(), qp.held_pairs);
        assert!(pairs > 0, "a level below the first holds the levels above");
        let y = &qp.held_point;
        assert!(
            y.amax() > 0.0,
            "tick {}: held_point is zeros",
            i.extra["tick"]
        );
        for k in 0..pairs {
            // The pair `a·x ≥ c − τ`, `−a·x ≥ −c − τ`: the centre and the half-width.
            let r = m - 2 * pairs + 2 * k;
            let a = qp.g.row(r);
            let (lo, hi) = (qp.h[r], -qp.h[r + 1]);
            let ay = a.dot(&y.transpose());
            let terms: f64 = a.iter().zip(y.iter()).map(|(g, x)| (g * x).abs()).sum();
            let off = (ay - 0.5 * (lo + hi)).abs();
            // The centre is the row's value at the level above's answer: met to rounding,
            // not to the band's half-width (which any point of the level would meet).
            assert!(
                off <= 1e-12 * (terms + lo.abs()),
                "tick {}: held row {k} at the point is {off:e} off its centre (band {:e})",
                i.extra["tick"],
                0.5 * (hi - lo)
            );
        }
        held += 1;
    }
    // Three ticks, level 1 of each (level 0 is singular in this scene; level 1 pins
    // the answer, so level 2 is not solved).
    assert_eq!(held, 3, "{} instances", inst.len());
}
