//! The plots of a run: the joints (the paper's Figs. 7-8) and the suture-centre drift
//! (Figs. 9-11), as PNG and SVG.

use std::path::Path;

use fulcrum_core::Motion;
use fulcrum_plot::{Figure, Panel, Series, Unit};

/// Writes joints.png/svg and drift.png/svg into `out`. `q` holds one series per joint,
/// `drift` the x, y, z drift (m); `drift_source` is appended to the drift title (e.g.
/// ", from encoders and forward kinematics").
pub fn write_plots(
    out: &Path,
    name: &str,
    t: &[f64],
    joints: &[(String, Motion)],
    q: &[Vec<f64>],
    drift: &[Vec<f64>],
    drift_source: &str,
) -> Result<(), String> {
    let panels = joints
        .iter()
        .zip(q)
        .map(|((j, m), v)| {
            let unit = match m {
                Motion::Linear => Unit::Scaled {
                    factor: 1e3,
                    label: "mm".into(),
                },
                Motion::Angular => Unit::Scaled {
                    factor: 180.0 / std::f64::consts::PI,
                    label: "deg".into(),
                },
            };
            // Like the paper's Figs. 7-8, a joint that barely moves is drawn flat: each
            // panel spans at least 1 mm or 1 deg, so solver-level noise (1e-12) does not
            // fill the panel.
            let min_span = match m {
                Motion::Linear => 1e-3,
                Motion::Angular => 1f64.to_radians(),
            };
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(*x), b.max(*x))
                });
            let mut panel = Panel::new(
                j.clone(),
                unit,
                vec![Series::new(j.clone(), t.to_vec(), v.clone())],
            );
            if lo.is_finite() && hi - lo < min_span {
                let mid = 0.5 * (lo + hi);
                panel.y_range = Some((mid - 0.5 * min_span, mid + 0.5 * min_span));
            }
            panel
        })
        .collect();
    let mut fig = Figure::new(format!("Joint motions: {name}"), "time [s]", panels);
    fig.height_px = Figure::default_height(joints.len());
    let plot_err = |e: fulcrum_plot::PlotError| e.to_string();
    fulcrum_plot::write_png(&fig, &out.join("joints.png")).map_err(plot_err)?;
    fulcrum_plot::write_svg(&fig, &out.join("joints.svg")).map_err(plot_err)?;
    let panels = ["x", "y", "z"]
        .iter()
        .zip(drift)
        .map(|(axis, v)| {
            Panel::new(
                format!("{axis} error"),
                Unit::AutoSi("m".into()),
                vec![Series::new(
                    format!("p_g,{axis} − p_g,start,{axis}"),
                    t.to_vec(),
                    v.clone(),
                )],
            )
        })
        .collect();
    let mut fig = Figure::new(
        format!("Suture-centre drift p_g − p_g,start (world{drift_source}): {name}"),
        "time [s]",
        panels,
    );
    fig.height_px = Figure::default_height(3);
    fulcrum_plot::write_png(&fig, &out.join("drift.png")).map_err(plot_err)?;
    fulcrum_plot::write_svg(&fig, &out.join("drift.svg")).map_err(plot_err)?;
    Ok(())
}
