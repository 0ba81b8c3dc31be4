//! A run's folder: claimed under `runs/` with a UTC stamp, listed after a failed write, and
//! the QP dump written into it.

use std::path::{Path, PathBuf};

use fulcrum_core::qpfile::{self, Instance};
use fulcrum_report::RunInfo;
use fulcrum_runtime::{Ended, RunReport};
use serde_json::{json, Map};

/// The current UTC time as `YYYYMMDDTHHMMSS`.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// Claims a new folder `runs/NAME-UTCSTAMP` for a run's outputs (the scene's name is a
/// safe one: the scene refuses others). Two runs of one scene started in the same second
/// (the stamp's resolution) each get their own: the second is `NAME-UTCSTAMP-2`, the
/// folder claimed by `create_dir`, which only one of them can win.
pub fn new_run_dir(scene: &str) -> Result<PathBuf, String> {
    let runs = PathBuf::from("runs");
    std::fs::create_dir_all(&runs)
        .map_err(|e| format!("{}: cannot create: {e}", runs.display()))?;
    let stamp = utc_stamp();
    for k in 1..=1000 {
        let name = match k {
            1 => format!("{scene}-{stamp}"),
            k => format!("{scene}-{stamp}-{k}"),
        };
        let dir = runs.join(name);
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(format!("{}: cannot create: {e}", dir.display())),
        }
    }
    Err(format!(
        "{}: a thousand runs of `{scene}` started this second; give --out",
        runs.display()
    ))
}

/// A write after the run failed: the run ends as an I/O error unless it had already
/// ended otherwise (a FAULT stays the FAULT; the failure is reported beside it).
pub(crate) fn fail_io(ended: &mut Ended, msg: String) {
    if *ended == Ended::Completed {
        *ended = Ended::IoError(msg);
    }
}

/// Every file of a run's folder with its size, and for a CSV its whole rows: what exists
/// after a run whose writes failed.
pub fn on_disk(out: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return vec![format!("(the folder cannot be read)")];
    };
    let mut names: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    names.sort();
    names
        .iter()
        .filter(|p| p.file_name().is_some_and(|n| n != ".fulcrum-run.lock"))
        .map(|p| {
            let name = p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned();
            let size = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
            if p.extension().is_some_and(|x| x == "csv") {
                let rows = std::fs::read(p)
                    .map(|b| b.iter().filter(|c| **c == b'\n').count())
                    .unwrap_or(0);
                format!("{name}: {size} bytes, {rows} whole lines (the header and rows)")
            } else {
                format!("{name}: {size} bytes")
            }
        })
        .collect()
}

/// The QPs of the ticks asked for, as a QP file (docs/qp-format.md).
pub(crate) fn write_dump(
    file: std::fs::File,
    path: &Path,
    info: &RunInfo,
    report: &mut RunReport,
) -> Result<(), String> {
    let dumps: Vec<Instance> = std::mem::take(&mut report.dumps)
        .into_iter()
        .map(|d| {
            let mut extra = Map::new();
            extra.insert("tick".into(), json!(d.tick));
            extra.insert("t".into(), json!(d.t));
            extra.insert("level".into(), json!(d.level));
            extra.insert("status".into(), json!(d.status));
            extra.insert("s".into(), json!(d.s));
            Instance {
                qp: d.qp,
                x_ref: None,
                x: d.x,
                solve_us: Some(d.solve_us),
                extra,
            }
        })
        .collect();
    let meta = json!({
        "description": format!("QPs solved by fulcrum run of scene {}", info.scene),
        "form": "min 1/2 x^T P x + q^T x  s.t.  G x >= h ; equivalently min 1/2||A_ls x - b_ls||^2",
        "split_form": "rows [0,m_gen) general; rows [m_gen, m_gen+n) are x >= lb; rows [m_gen+n, m) are -x >= -ub",
        "units": "SI: m, rad, s; x = s_dot (m/s, rad/s)",
        "dt": info.dt,
        "joints": info.joints.iter().map(|(j, _)| j.clone()).collect::<Vec<_>>(),
        "solver": info.solvers,
    });
    qpfile::write_to(file, path, meta, &dumps).map_err(|e| e.to_string())
}
