//! Layout and drawing of a [`Figure`] on any plotters backend.
//!
//! Plotters is used as the drawing layer (backends, font rasterisation,
//! paths, text); the layout, ticks and clipping are done here, in device
//! pixels, so that the SVG and the PNG of one figure look the same and so
//! that tick generation copes with ranges plotters' own cannot (see
//! `ticks.rs`).

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{FontDesc, FontFamily, FontStyle, FontTransform};

use crate::data::{self, Clipped};
use crate::ticks::{self, Ticks};
use crate::{Figure, PlotError, Unit};

/// The family the embedded font is registered under. It doubles as the SVG
/// `font-family` value, so SVG viewers use DejaVu Sans when they have it
/// (matching the metrics the layout was computed with) and fall back to any
/// sans-serif face otherwise.
pub(crate) const FONT_FAMILY: &str = "DejaVu Sans, sans-serif";

/// DejaVu Sans (ascender - descender) / units-per-em = (1901 + 483) / 2048.
/// ab_glyph scales a font so that this height equals the requested size.
const DEJAVU_HEIGHT_PER_EM: f64 = 2384.0 / 2048.0;
/// Heights above the baseline in em, used to centre text on a tick and to
/// size the text bands. Digits and capitals are ~0.73 em tall.
const CAP_HEIGHT: f64 = 0.73;
const ASCENT: f64 = 0.76;
const DESCENT: f64 = 0.24;

/// matplotlib's "tab10" colours: distinguishable, and familiar to readers.
const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x17, 0xbe, 0xcf),
];
const TEXT: RGBColor = RGBColor(0x20, 0x20, 0x20);
const FRAME: RGBColor = RGBColor(0x30, 0x30, 0x30);
const GRID: RGBColor = RGBColor(0xdc, 0xdc, 0xdc);

/// How a backend places text. Plotters' SVG and ab_glyph bitmap paths put
/// the baseline at different depths below a "top" anchor and interpret the
/// font size differently, so positions are computed from the baseline and
/// converted per backend.
#[derive(Clone, Copy, Debug)]
pub(crate) enum TextMetrics {
    Svg,
    Bitmap,
}

impl TextMetrics {
    /// Plotters font size that yields an em of `em` pixels.
    fn size(self, em: f64) -> f64 {
        match self {
            // plotters-svg writes font-size = size / 1.24.
            TextMetrics::Svg => em * 1.24,
            TextMetrics::Bitmap => em * DEJAVU_HEIGHT_PER_EM,
        }
    }

    /// Distance from a `VPos::Top` anchor down to the baseline.
    fn top_to_baseline(self, em: f64) -> f64 {
        match self {
            // plotters-svg emits dy="0.76em".
            TextMetrics::Svg => 0.76 * em,
            // plotters' ab_glyph rasteriser puts the baseline at size / 2.
            TextMetrics::Bitmap => 0.5 * self.size(em),
        }
    }
}

/// Width in pixels of `text` at an em of `em`, from the embedded font's
/// advances (the same for every backend, so the layout is too).
fn text_width(text: &str, em: f64) -> f64 {
    if text.is_empty() {
        return 0.0;
    }
    let font = FontDesc::new(
        FontFamily::Name(FONT_FAMILY),
        em * DEJAVU_HEIGHT_PER_EM,
        FontStyle::Normal,
    );
    match font.box_size(text) {
        Ok((w, _)) => f64::from(w),
        // The font is registered before any layout; if a lookup still
        // failed, an average-advance estimate keeps the layout sane.
        Err(_) => 0.6 * em * text.chars().count() as f64,
    }
}

/// `text`, shortened with an ellipsis until it fits in `max_w` pixels.
fn fit(text: &str, em: f64, max_w: f64) -> String {
    if text_width(text, em) <= max_w {
        return text.to_string();
    }
    let mut chars: Vec<char> = text.chars().collect();
    while !chars.is_empty() {
        chars.pop();
        let s: String = chars.iter().collect::<String>() + "…";
        if text_width(&s, em) <= max_w {
            return s;
        }
    }
    String::new()
}

/// Em that makes `text` fit `max_w`, but no smaller than `min_frac` of `em`.
fn shrink_to_fit(text: &str, em: f64, max_w: f64, min_frac: f64) -> f64 {
    let w = text_width(text, em);
    if w <= max_w || w <= 0.0 {
        em
    } else {
        (em * max_w / w).max(em * min_frac)
    }
}

struct PreparedSeries {
    label: String,
    segments: Vec<Vec<(f64, f64)>>,
}

struct PreparedPanel {
    y_label: String,
    series: Vec<PreparedSeries>,
    /// Y range in display units.
    y: (f64, f64),
}

/// Display factor and unit text for a panel, given the magnitude of what it
/// shows (in data units).
fn display_unit(unit: &Unit, max_abs: f64) -> (f64, String) {
    match unit {
        Unit::Fixed(label) => (1.0, label.clone()),
        Unit::Scaled { factor, label } => (*factor, label.clone()),
        Unit::AutoSi(base) => {
            let (prefix, factor) = ticks::si_prefix(max_abs);
            (factor, format!("{prefix}{base}"))
        }
    }
}

fn usable_range(r: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match r {
        Some((a, b)) if data::plottable(a) && data::plottable(b) => Some((a.min(b), a.max(b))),
        _ => None,
    }
}

fn prepare(fig: &Figure) -> (Vec<PreparedPanel>, (f64, f64)) {
    let mut panels = Vec::with_capacity(fig.panels.len());
    for p in &fig.panels {
        let fixed = usable_range(p.y_range);
        // The magnitude that picks an SI prefix: what the axis will span.
        let max_abs = match fixed {
            Some((a, b)) => a.abs().max(b.abs()),
            None => p
                .series
                .iter()
                .flat_map(|s| data::segments(&s.x, &s.y, 1.0))
                .flatten()
                .fold(0.0f64, |m, (_, y)| m.max(y.abs())),
        };
        let (factor, unit) = display_unit(&p.unit, max_abs);
        let series: Vec<PreparedSeries> = p
            .series
            .iter()
            .map(|s| PreparedSeries {
                label: s.label.clone(),
                segments: data::segments(&s.x, &s.y, factor),
            })
            .collect();
        let scaled_fixed = fixed
            .map(|(a, b)| (a * factor, b * factor))
            .filter(|&(a, b)| data::plottable(a) && data::plottable(b))
            .map(|(a, b)| (a.min(b), a.max(b)));
        let y = match scaled_fixed {
            // A caller's range is used exactly, unless it is empty.
            Some((a, b)) => data::widen_degenerate(a, b),
            None => {
                let ext = data::extent(
                    series
                        .iter()
                        .flat_map(|s| s.segments.iter().flatten().map(|p| p.1)),
                );
                match ext {
                    Some((a, b)) => data::padded(a, b),
                    None => (0.0, 1.0),
                }
            }
        };
        let y_label = if unit.is_empty() {
            p.y_label.clone()
        } else if p.y_label.is_empty() {
            format!("[{unit}]")
        } else {
            format!("{} [{unit}]", p.y_label)
        };
        panels.push(PreparedPanel { y_label, series, y });
    }
    // One time axis for all panels, tight to the data: a run's plot should
    // start and end where the run does.
    let x_ext = data::extent(
        panels
            .iter()
            .flat_map(|p| p.series.iter())
            .flat_map(|s| s.segments.iter().flatten().map(|p| p.0)),
    );
    let x = match x_ext {
        Some((a, b)) => data::widen_degenerate(a, b),
        None => (0.0, 1.0),
    };
    (panels, x)
}

struct Sizes {
    /// Device pixels per output pixel (supersampling factor).
    k: f64,
    em_tick: f64,
    em_label: f64,
    em_title: f64,
    em_legend: f64,
    margin: f64,
    tick_len: f64,
    panel_gap: f64,
    line_w: u32,
    grid_w: u32,
    frame_w: u32,
}

impl Sizes {
    fn new(width_px: u32, k: f64) -> Self {
        // Text scales with the figure width so a wide figure shrunk into a
        // paper column keeps readable labels; clamped so tiny or huge
        // figures stay sensible.
        let ui = (f64::from(width_px) / 1000.0).clamp(0.7, 3.0) * k;
        let em_tick = 15.0 * ui;
        // Widths above one pixel are kept even: plotters' bitmap
        // polygoniser truncates the half-width at interior vertices but
        // rounds it at the ends, so odd widths make a visible step near
        // each line end.
        let px = |v: f64| {
            let w = (v * ui).round().max(1.0) as u32;
            if w > 1 {
                ((v * ui / 2.0).round() as u32 * 2).max(2)
            } else {
                w
            }
        };
        Sizes {
            k,
            em_tick,
            em_label: 16.0 * ui,
            em_title: 19.0 * ui,
            em_legend: 14.0 * ui,
            margin: 0.8 * em_tick,
            tick_len: 0.35 * em_tick,
            // Room for the half-height of the tick labels at the bottom of
            // one panel and the top of the next, plus air.
            panel_gap: 1.3 * em_tick,
            line_w: px(1.5),
            grid_w: px(1.0),
            frame_w: px(1.0),
        }
    }
}

impl Sizes {
    /// Round a device coordinate to the centre of an output pixel. A line
    /// one output pixel wide drawn there covers exactly one pixel after
    /// downsampling instead of two half-grey ones. Without supersampling
    /// (SVG) this is plain rounding.
    fn snap(&self, v: f64) -> f64 {
        if self.k >= 2.0 {
            (v / self.k).floor() * self.k + self.k / 2.0
        } else {
            v.round()
        }
    }
}

#[derive(Clone)]
struct LegendEntry {
    text: String,
    color: RGBColor,
}

struct PanelLayout {
    top: f64,
    bottom: f64,
    y: (f64, f64),
    y_ticks: Ticks,
    y_label: String,
    y_label_em: f64,
    /// Legend columns, each a list of entries.
    legend: Vec<Vec<LegendEntry>>,
    legend_col_w: Vec<f64>,
}

struct Layout {
    s: Sizes,
    x0: f64,
    x1: f64,
    x: (f64, f64),
    x_ticks: Ticks,
    panels: Vec<PanelLayout>,
    title: String,
    title_em: f64,
    title_cx: f64,
    title_baseline: f64,
    x_label: String,
    x_label_em: f64,
    x_tick_baseline: f64,
    x_label_baseline: f64,
    y_label_baseline_x: f64,
    legend_x: f64,
}

fn y_ticks(y: (f64, f64), height: f64, s: &Sizes) -> Ticks {
    let t = ticks::choose_ticks(y.0, y.1, height, |_| 2.2 * s.em_tick);
    if t.values.len() >= 2 {
        return t;
    }
    // Short panels: accept tighter labels rather than a single tick.
    let tight = ticks::choose_ticks(y.0, y.1, height, |_| 1.25 * s.em_tick);
    if tight.values.len() > t.values.len() {
        tight
    } else {
        t
    }
}

fn x_ticks(x: (f64, f64), width: f64, s: &Sizes) -> Ticks {
    ticks::choose_ticks(x.0, x.1, width, |labels| {
        let w = labels
            .iter()
            .map(|l| text_width(l, s.em_tick))
            .fold(3.0 * s.em_tick, f64::max);
        w + 1.5 * s.em_tick
    })
}

/// A panel between `top` and `bottom` (pixel centres): its y ticks, its y label fitted to
/// its height, and its legend.
fn panel_layout(p: &PreparedPanel, top: f64, bottom: f64, w: f64, s: &Sizes) -> PanelLayout {
    let height = bottom - top;
    let y_ticks = y_ticks(p.y, height, s);
    // Rotated labels must fit the panel height; shrink, then (for
    // unreasonably long labels only) cut with an ellipsis.
    let y_label_em = shrink_to_fit(&p.y_label, s.em_label, height, 0.6);
    let y_label = fit(&p.y_label, y_label_em, height + 0.5 * s.panel_gap);
    let (legend, legend_col_w) = legend_of(p, height, w, s);
    PanelLayout {
        top,
        bottom,
        y: p.y,
        y_ticks,
        y_label,
        y_label_em,
        legend,
        legend_col_w,
    }
}

/// A panel's legend in columns (none for a single series), and each column's width.
fn legend_of(
    p: &PreparedPanel,
    height: f64,
    w: f64,
    s: &Sizes,
) -> (Vec<Vec<LegendEntry>>, Vec<f64>) {
    let mut legend = Vec::new();
    let mut legend_col_w = Vec::new();
    if p.series.len() > 1 {
        let row_h = 1.35 * s.em_legend;
        let rows = ((height / row_h).floor() as usize).max(1);
        // The legend may take at most ~30 % of the width; with many
        // columns the labels are shortened rather than squeezing the
        // plot.
        let cols = p.series.len().div_ceil(rows);
        let max_text = (0.3 * w / cols as f64 - 3.3 * s.em_legend).max(2.0 * s.em_legend);
        let entries: Vec<LegendEntry> = p
            .series
            .iter()
            .enumerate()
            .map(|(j, se)| LegendEntry {
                text: fit(&se.label, s.em_legend, max_text),
                color: PALETTE[j % PALETTE.len()],
            })
            .collect();
        for chunk in entries.chunks(rows) {
            let tw = chunk
                .iter()
                .map(|e| text_width(&e.text, s.em_legend))
                .fold(0.0, f64::max);
            legend_col_w.push(2.3 * s.em_legend + tw + 1.0 * s.em_legend);
            legend.push(chunk.to_vec());
        }
    }
    (legend, legend_col_w)
}

/// Horizontal bands, left to right (the y labels, the tick labels, the plot, the
/// legend): the plot's left and right edges and its x ticks, or `None` when the plot
/// would be too narrow.
fn horizontal_bands(
    panels: &[PanelLayout],
    x: (f64, f64),
    w: f64,
    s: &Sizes,
) -> Option<(f64, f64, Ticks)> {
    let any_y_label = panels.iter().any(|p| !p.y_label.is_empty());
    let y_label_band = if any_y_label {
        (ASCENT + DESCENT) * s.em_label + 0.5 * s.em_tick
    } else {
        0.0
    };
    let tick_label_w = panels
        .iter()
        .flat_map(|p| p.y_ticks.labels.iter())
        .map(|l| text_width(l, s.em_tick))
        .fold(0.0, f64::max);
    let x0 = s.snap(s.margin + y_label_band + tick_label_w + 0.3 * s.em_tick + s.tick_len);
    let legend_w = panels
        .iter()
        .map(|p| p.legend_col_w.iter().sum::<f64>())
        .fold(0.0, f64::max);
    let right = if legend_w > 0.0 {
        0.8 * s.em_tick + legend_w
    } else {
        s.margin
    };
    let mut x1 = s.snap(w - right);
    if x1 - x0 < 4.0 * s.em_tick {
        return None;
    }
    let mut x_ticks = x_ticks(x, x1 - x0, s);
    // The last x label is centred on its tick and may stick out past the
    // right edge; pull the plot in once so it stays on the canvas.
    if let (Some(&v), Some(l)) = (x_ticks.values.last(), x_ticks.labels.last()) {
        let cx = x0 + (v - x.0) / (x.1 - x.0) * (x1 - x0);
        let overhang = cx + 0.5 * text_width(l, s.em_tick) - (w - 0.4 * s.margin);
        if overhang > 0.0 && legend_w == 0.0 {
            x1 = s.snap(x1 - overhang);
            x_ticks = self::x_ticks(x, x1 - x0, s);
        }
    }
    Some((x0, x1, x_ticks))
}

fn layout(fig: &Figure, k: f64) -> Result<(Layout, Vec<PreparedPanel>), PlotError> {
    let s = Sizes::new(fig.width_px, k);
    let w = f64::from(fig.width_px) * k;
    let h = f64::from(fig.height_px) * k;
    let (prepared, x) = prepare(fig);
    let n = prepared.len();
    let too_small = || PlotError::TooSmall {
        width: fig.width_px,
        height: fig.height_px,
        panels: n,
    };

    // Vertical bands, top to bottom.
    let title = fig.title.clone();
    let title_em = shrink_to_fit(&title, s.em_title, w - 2.0 * s.margin, 0.6);
    let title_baseline = s.margin + ASCENT * title_em;
    let mut top = s.margin;
    if !title.is_empty() {
        top = title_baseline + DESCENT * title_em + 0.5 * s.em_tick;
    }
    // Half a tick label can stick out above the first panel.
    top += 0.5 * s.em_tick;
    let x_tick_band = s.tick_len + 0.35 * s.em_tick + (CAP_HEIGHT + DESCENT) * s.em_tick;
    let x_label_band = if fig.x_label.is_empty() {
        0.0
    } else {
        0.4 * s.em_tick + (ASCENT + DESCENT) * s.em_label
    };
    let bottom = h - s.margin - x_tick_band - x_label_band;
    let ph = (bottom - top - (n as f64 - 1.0) * s.panel_gap) / n as f64;
    if ph < 2.5 * s.em_tick {
        return Err(too_small());
    }

    let panels: Vec<PanelLayout> = prepared
        .iter()
        .enumerate()
        .map(|(i, p)| {
            // On pixel centres, so frame and grid lines are crisp.
            let pt = s.snap(top + i as f64 * (ph + s.panel_gap));
            let pb = s.snap(top + i as f64 * (ph + s.panel_gap) + ph);
            panel_layout(p, pt, pb, w, &s)
        })
        .collect();

    let Some((x0, x1, x_ticks)) = horizontal_bands(&panels, x, w, &s) else {
        return Err(too_small());
    };

    // Centre the title over the plot area, as readers expect, unless it
    // only fits centred on the whole figure.
    let plot_cx = (x0 + x1) / 2.0;
    let room = 2.0 * (plot_cx - s.margin).min(w - s.margin - plot_cx);
    let title_cx = if text_width(&title, title_em) <= room {
        plot_cx
    } else {
        w / 2.0
    };
    let title = fit(&title, title_em, w - 2.0 * s.margin);

    let last_bottom = panels.last().map_or(bottom, |p| p.bottom);
    let x_tick_baseline = last_bottom + s.tick_len + 0.35 * s.em_tick + CAP_HEIGHT * s.em_tick;
    let x_label_em = shrink_to_fit(&fig.x_label, s.em_label, x1 - x0, 0.6);
    let x_label = fit(&fig.x_label, x_label_em, w - 2.0 * s.margin);
    let x_label_baseline =
        x_tick_baseline + DESCENT * s.em_tick + 0.4 * s.em_tick + ASCENT * x_label_em;
    Ok((
        Layout {
            x0,
            x1,
            x,
            x_ticks,
            panels,
            title,
            title_em,
            title_cx,
            title_baseline,
            x_label,
            x_label_em,
            x_tick_baseline,
            x_label_baseline,
            y_label_baseline_x: s.margin + ASCENT * s.em_label,
            legend_x: x1 + 0.8 * s.em_tick,
            s,
        },
        prepared,
    ))
}

type DrawResult = Result<(), String>;

struct Canvas<'a, DB: DrawingBackend> {
    root: &'a DrawingArea<DB, Shift>,
    metrics: TextMetrics,
}

impl<DB: DrawingBackend> Canvas<'_, DB> {
    fn err<E: std::fmt::Debug>(e: E) -> String {
        format!("{e:?}")
    }

    fn style(&self, em: f64, color: &RGBColor, h: HPos) -> TextStyle<'static> {
        FontDesc::new(
            FontFamily::Name(FONT_FAMILY),
            self.metrics.size(em),
            FontStyle::Normal,
        )
        .color(color)
        .pos(Pos::new(h, VPos::Top))
    }

    /// Horizontal text whose baseline is at `baseline`.
    fn text(
        &self,
        s: &str,
        em: f64,
        x: f64,
        baseline: f64,
        h: HPos,
        color: &RGBColor,
    ) -> DrawResult {
        if s.is_empty() {
            return Ok(());
        }
        let y = baseline - self.metrics.top_to_baseline(em);
        self.root
            .draw_text(
                s,
                &self.style(em, color, h),
                (x.round() as i32, y.round() as i32),
            )
            .map_err(Self::err)
    }

    /// Text reading bottom to top, centred on `y_center`, baseline at
    /// `baseline_x` (the glyphs extend to its left).
    fn text_up(
        &self,
        s: &str,
        em: f64,
        baseline_x: f64,
        y_center: f64,
        color: &RGBColor,
    ) -> DrawResult {
        if s.is_empty() {
            return Ok(());
        }
        let x = baseline_x - self.metrics.top_to_baseline(em);
        let style = self
            .style(em, color, HPos::Center)
            .transform(FontTransform::Rotate270);
        self.root
            .draw_text(s, &style, (x.round() as i32, y_center.round() as i32))
            .map_err(Self::err)
    }

    fn line(&self, pts: Vec<(i32, i32)>, color: &RGBColor, w: u32) -> DrawResult {
        self.root
            .draw(&PathElement::new(pts, color.stroke_width(w)))
            .map_err(Self::err)
    }
}

/// Device pixel of a data value on an axis spanning `(lo, hi)` drawn from
/// pixel `a` to pixel `b`.
/// Splits a polyline at every turn sharper than 120° (the next segment goes back on the
/// previous one). Plotters joins thick lines with miters, and a miter at a near-reversal
/// is a spike many times the line width long: dense data that jumps up and down (encoder
/// quantization, noise) drew spikes far outside its panel. Split there, the runs meet at
/// the vertex and nothing sticks out.
fn split_sharp_turns(pts: Vec<(i32, i32)>) -> Vec<Vec<(i32, i32)>> {
    if pts.len() < 3 {
        return vec![pts];
    }
    let mut runs = Vec::new();
    let mut cur = vec![pts[0], pts[1]];
    for k in 2..pts.len() {
        let (a, b, c) = (pts[k - 2], pts[k - 1], pts[k]);
        let u = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
        let v = (f64::from(c.0 - b.0), f64::from(c.1 - b.1));
        let dot = u.0 * v.0 + u.1 * v.1;
        let norms = (u.0.hypot(u.1)) * (v.0.hypot(v.1));
        if norms > 0.0 && dot < -0.5 * norms {
            runs.push(std::mem::replace(&mut cur, vec![b]));
        }
        cur.push(c);
    }
    runs.push(cur);
    runs
}

fn to_px(v: f64, (lo, hi): (f64, f64), a: f64, b: f64) -> f64 {
    a + (v - lo) / (hi - lo) * (b - a)
}

/// Draw `fig` on `root`; `k` is the supersampling factor the backend's size
/// already includes.
pub(crate) fn draw<DB: DrawingBackend>(
    fig: &Figure,
    root: &DrawingArea<DB, Shift>,
    metrics: TextMetrics,
    k: f64,
) -> Result<(), PlotError> {
    let (l, prepared) = layout(fig, k)?;
    let c = Canvas { root, metrics };
    draw_layout(&c, &l, &prepared).map_err(|message| PlotError::Render {
        format: match metrics {
            TextMetrics::Svg => "svg",
            TextMetrics::Bitmap => "png",
        },
        message,
    })
}

/// A panel's data-to-pixel maps.
struct PanelPx<'a> {
    l: &'a Layout,
    pl: &'a PanelLayout,
}

impl PanelPx<'_> {
    fn xi(&self, v: f64) -> i32 {
        to_px(v, self.l.x, self.l.x0, self.l.x1).round() as i32
    }
    fn yi(&self, v: f64) -> i32 {
        to_px(v, self.pl.y, self.pl.bottom, self.pl.top).round() as i32
    }
    // Grid lines and ticks sit on output-pixel centres (see `snap`).
    fn xg(&self, v: f64) -> i32 {
        self.l.s.snap(to_px(v, self.l.x, self.l.x0, self.l.x1)) as i32
    }
    fn yg(&self, v: f64) -> i32 {
        self.l
            .s
            .snap(to_px(v, self.pl.y, self.pl.bottom, self.pl.top)) as i32
    }
}

fn draw_layout<DB: DrawingBackend>(
    c: &Canvas<'_, DB>,
    l: &Layout,
    prepared: &[PreparedPanel],
) -> DrawResult {
    c.root.fill(&WHITE).map_err(Canvas::<DB>::err)?;
    let n = l.panels.len();
    for (i, (pl, pp)) in l.panels.iter().zip(prepared).enumerate() {
        let px = PanelPx { l, pl };
        // Grid first, so data and frame are drawn over it.
        draw_grid(c, &px)?;
        draw_series(c, &px, pp)?;
        draw_axes(c, &px)?;
        draw_legend(c, &px)?;
        if i + 1 == n {
            for (&v, label) in l.x_ticks.values.iter().zip(&l.x_ticks.labels) {
                c.text(
                    label,
                    l.s.em_tick,
                    f64::from(px.xg(v)),
                    l.x_tick_baseline,
                    HPos::Center,
                    &TEXT,
                )?;
            }
        }
    }
    c.text(
        &l.x_label,
        l.x_label_em,
        (l.x0 + l.x1) / 2.0,
        l.x_label_baseline,
        HPos::Center,
        &TEXT,
    )?;
    c.text(
        &l.title,
        l.title_em,
        l.title_cx,
        l.title_baseline,
        HPos::Center,
        &TEXT,
    )?;
    c.root.present().map_err(Canvas::<DB>::err)?;
    Ok(())
}

fn draw_grid<DB: DrawingBackend>(c: &Canvas<'_, DB>, px: &PanelPx) -> DrawResult {
    let (l, pl, s) = (px.l, px.pl, &px.l.s);
    for &v in &l.x_ticks.values {
        let x = px.xg(v);
        c.line(
            vec![(x, pl.top as i32), (x, pl.bottom as i32)],
            &GRID,
            s.grid_w,
        )?;
    }
    for &v in &pl.y_ticks.values {
        let y = px.yg(v);
        c.line(vec![(l.x0 as i32, y), (l.x1 as i32, y)], &GRID, s.grid_w)?;
    }
    Ok(())
}

/// Each series decimated to the plot's columns, clipped to the panel, drawn as lines
/// (split at sharp turns) and isolated points as dots.
fn draw_series<DB: DrawingBackend>(
    c: &Canvas<'_, DB>,
    px: &PanelPx,
    pp: &PreparedPanel,
) -> DrawResult {
    let (l, pl, s) = (px.l, px.pl, &px.l.s);
    let columns = (l.x1 - l.x0).max(1.0) as usize;
    for (j, se) in pp.series.iter().enumerate() {
        let color = PALETTE[j % PALETTE.len()];
        let mut clipped = Clipped::default();
        for seg in &se.segments {
            let seg = data::decimate(seg.clone(), l.x, columns);
            data::clip(&seg, l.x, pl.y, &mut clipped);
        }
        for poly in clipped.lines {
            let mut pts: Vec<(i32, i32)> =
                poly.iter().map(|&(x, y)| (px.xi(x), px.yi(y))).collect();
            pts.dedup();
            if pts.len() == 1 {
                // Entirely within one pixel: still show it.
                pts.push(pts[0]);
            }
            for run in split_sharp_turns(pts) {
                c.line(run, &color, s.line_w)?;
            }
        }
        let r = (1.6 * f64::from(s.line_w)).round().max(2.0) as i32;
        for (x, y) in clipped.dots {
            c.root
                .draw(&Circle::new((px.xi(x), px.yi(y)), r, color.filled()))
                .map_err(Canvas::<DB>::err)?;
        }
    }
    Ok(())
}

/// The frame, the ticks with the y tick labels, and the y label.
fn draw_axes<DB: DrawingBackend>(c: &Canvas<'_, DB>, px: &PanelPx) -> DrawResult {
    let (l, pl, s) = (px.l, px.pl, &px.l.s);
    let (x0, top, bottom) = (l.x0, pl.top, pl.bottom);
    c.root
        .draw(&Rectangle::new(
            [(x0 as i32, top as i32), (l.x1 as i32, bottom as i32)],
            FRAME.stroke_width(s.frame_w),
        ))
        .map_err(Canvas::<DB>::err)?;
    let tl = s.tick_len;
    for (&v, label) in pl.y_ticks.values.iter().zip(&pl.y_ticks.labels) {
        let py = px.yg(v);
        c.line(
            vec![((x0 - tl) as i32, py), (x0 as i32, py)],
            &FRAME,
            s.frame_w,
        )?;
        let baseline = f64::from(py) + 0.5 * CAP_HEIGHT * s.em_tick;
        c.text(
            label,
            s.em_tick,
            x0 - tl - 0.3 * s.em_tick,
            baseline,
            HPos::Right,
            &TEXT,
        )?;
    }
    for &v in &l.x_ticks.values {
        let x = px.xg(v);
        c.line(
            vec![(x, bottom as i32), (x, (bottom + tl) as i32)],
            &FRAME,
            s.frame_w,
        )?;
    }
    c.text_up(
        &pl.y_label,
        pl.y_label_em,
        l.y_label_baseline_x,
        (top + bottom) / 2.0,
        &TEXT,
    )
}

/// The legend beside the panel, so it never hides data.
fn draw_legend<DB: DrawingBackend>(c: &Canvas<'_, DB>, px: &PanelPx) -> DrawResult {
    let (l, pl, s) = (px.l, px.pl, &px.l.s);
    let mut lx = l.legend_x;
    for (col, width) in pl.legend.iter().zip(&pl.legend_col_w) {
        for (row, e) in col.iter().enumerate() {
            let cy = pl.top + (row as f64 + 0.5) * 1.35 * s.em_legend;
            let cyi = cy.round() as i32;
            c.line(
                vec![(lx as i32, cyi), ((lx + 1.8 * s.em_legend) as i32, cyi)],
                &e.color,
                s.line_w + if s.line_w > 1 { 2 } else { 1 },
            )?;
            c.text(
                &e.text,
                s.em_legend,
                lx + 2.3 * s.em_legend,
                cy + 0.5 * CAP_HEIGHT * s.em_legend,
                HPos::Left,
                &TEXT,
            )?;
        }
        lx += width;
    }
    Ok(())
}
