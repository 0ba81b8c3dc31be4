//! The plots of a run: the joints (the paper's Figs. 7-8), the suture-centre drift
//! (Figs. 9-11) in a scene with a suture task, and the task outputs (a fixture's closest
//! distance, a clearance's distance, the suture's drift, ...), as PNG and SVG.

use std::path::Path;

use fulcrum_core::Motion;
use fulcrum_plot::{Figure, Panel, Series, Unit};

use crate::Figures;

/// What the plots draw.
#[derive(Clone, Debug)]
pub struct PlotData<'a> {
    /// The scene's name (in the titles).
    pub name: &'a str,
    /// The times of the kept points.
    pub t: &'a [f64],
    /// The joints, name and kind.
    pub joints: &'a [(String, Motion)],
    /// One series per joint.
    pub q: &'a [Vec<f64>],
    /// The suture task, its frame and the x, y, z drift of that frame (m): `drift.png`.
    pub suture: Option<(&'a str, &'a str, &'a [Vec<f64>])>,
    /// Appended to the drift title (e.g. ", from encoders and forward kinematics").
    pub drift_source: &'a str,
    /// The task outputs' names and one series per output: `outputs.png` (when there are
    /// any).
    pub outputs: &'a [String],
    /// The outputs' series.
    pub output_values: &'a [Vec<f64>],
}

impl<'a> PlotData<'a> {
    /// The plots of a run's figures.
    pub fn of(
        name: &'a str,
        f: &'a Figures,
        joints: &'a [(String, Motion)],
        outputs: &'a [String],
        suture: Option<(&'a str, &'a str)>,
        measured: bool,
    ) -> Self {
        PlotData {
            name,
            t: &f.series.t,
            joints,
            q: f.joint_series(),
            suture: suture.zip(f.drift_series()).map(|((t, fr), d)| (t, fr, d)),
            drift_source: if measured {
                ", from encoders and forward kinematics"
            } else {
                ""
            },
            outputs,
            output_values: f.output_series(),
        }
    }

    /// The files [`write_plots`] writes.
    pub fn files(&self) -> Vec<&'static str> {
        let mut files = vec!["joints.png", "joints.svg"];
        if self.suture.is_some() {
            files.extend(["drift.png", "drift.svg"]);
        }
        if !self.outputs.is_empty() {
            files.extend(["outputs.png", "outputs.svg"]);
        }
        files
    }
}

/// Writes joints.png/svg, with a suture task drift.png/svg, and with task outputs
/// outputs.png/svg into `out`.
pub fn write_plots(out: &Path, p: &PlotData<'_>) -> Result<(), String> {
    let t = p.t;
    let panels = p
        .joints
        .iter()
        .zip(p.q)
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
    let mut fig = Figure::new(format!("Joint motions: {}", p.name), "time [s]", panels);
    fig.height_px = Figure::default_height(p.joints.len());
    let plot_err = |e: fulcrum_plot::PlotError| e.to_string();
    fulcrum_plot::write_png(&fig, &out.join("joints.png")).map_err(plot_err)?;
    fulcrum_plot::write_svg(&fig, &out.join("joints.svg")).map_err(plot_err)?;
    if let Some((task, frame, drift)) = p.suture {
        let panels = ["x", "y", "z"]
            .iter()
            .zip(drift)
            .map(|(axis, v)| {
                Panel::new(
                    format!("{axis} error"),
                    Unit::AutoSi("m".into()),
                    vec![Series::new(
                        format!("p_{axis} − p_start,{axis}"),
                        t.to_vec(),
                        v.clone(),
                    )],
                )
            })
            .collect();
        let mut fig = Figure::new(
            format!(
                "Suture-centre drift of `{task}` (frame {frame}) p − p_start (world{}): {}",
                p.drift_source, p.name
            ),
            "time [s]",
            panels,
        );
        fig.height_px = Figure::default_height(3);
        fulcrum_plot::write_png(&fig, &out.join("drift.png")).map_err(plot_err)?;
        fulcrum_plot::write_svg(&fig, &out.join("drift.svg")).map_err(plot_err)?;
    }
    if !p.outputs.is_empty() {
        // A task declares its outputs' names, not their units (each is in its task's SI
        // unit: m for a distance, ...): the values are drawn as they are.
        let panels = p
            .outputs
            .iter()
            .zip(p.output_values)
            .map(|(name, v)| {
                Panel::new(
                    name.clone(),
                    Unit::Fixed("SI".into()),
                    vec![Series::new(name.clone(), t.to_vec(), v.clone())],
                )
            })
            .collect();
        let mut fig = Figure::new(format!("Task outputs (SI): {}", p.name), "time [s]", panels);
        fig.height_px = Figure::default_height(p.outputs.len());
        fulcrum_plot::write_png(&fig, &out.join("outputs.png")).map_err(plot_err)?;
        fulcrum_plot::write_svg(&fig, &out.join("outputs.svg")).map_err(plot_err)?;
    }
    Ok(())
}
