//! Publication-style line plots for Fulcrum runs, written as SVG and PNG.
//!
//! A [`Figure`] is a stack of [`Panel`]s that share one x (time) axis, like
//! the "joint angles against time" figure of a robotics paper: each panel has
//! its own y label and unit, a grid, and a legend beside it when it shows more
//! than one [`Series`]. Tick labels handle both ±360 deg and 1e-12 m data;
//! [`Unit::AutoSi`] picks m, mm, µm, nm, ... per panel so that a drift plot
//! reads "3.2 nm" instead of "0.0000000032". Degenerate data (constant, empty,
//! single-point, NaN/Inf) is drawn as well as it can be and never panics.
//!
//! It is for writing the plots of a finished run to files. It is not an
//! interactive or real-time plotter, has no scatter/bar/log-scale/3-D plots,
//! does not share a y axis between panels, and does not use offset notation
//! (values like 180 ± 1e-7 get long tick labels).
//!
//! Implementation: `plotters` (0.3, no default features) is the drawing
//! layer: its SVG backend, its bitmap backend, and its `ab_glyph` font
//! support with DejaVu Sans embedded, so PNG text renders on machines with no
//! fonts installed. Layout, tick choice, clipping and thinning of dense data
//! are done in this crate (plotters' float ticks degenerate for ranges below
//! `f64::EPSILON`, and its text anchors differ between backends). PNGs are
//! rendered at up to four times the size and averaged down, which anti-aliases the
//! lines, then encoded with the `png` crate.
//!
//! # Example
//!
//! ```
//! use fulcrum_plot::{write_png, write_svg, Figure, Panel, Series, Unit};
//!
//! let t: Vec<f64> = (0..500).map(|i| i as f64 * 0.01).collect();
//! let q1: Vec<f64> = t.iter().map(|t| 90.0 * (t * 1.3).sin()).collect();
//! let ex: Vec<f64> = t.iter().map(|t| 2e-9 * (t * 7.0).cos()).collect();
//! let ey: Vec<f64> = t.iter().map(|t| 1e-9 * t).collect();
//! let fig = Figure::new(
//!     "Run 42",
//!     "time [s]",
//!     vec![
//!         Panel::new("q1", Unit::Fixed("deg".into()), vec![Series::new("q1", t.clone(), q1)]),
//!         Panel::new(
//!             "RCM drift",
//!             Unit::AutoSi("m".into()),
//!             vec![Series::new("x", t.clone(), ex), Series::new("y", t.clone(), ey)],
//!         ),
//!     ],
//! );
//! let dir = std::env::temp_dir();
//! write_svg(&fig, &dir.join("fulcrum-plot-doc.svg"))?;
//! write_png(&fig, &dir.join("fulcrum-plot-doc.png"))?;
//! # std::fs::remove_file(dir.join("fulcrum-plot-doc.svg")).ok();
//! # std::fs::remove_file(dir.join("fulcrum-plot-doc.png")).ok();
//! # Ok::<(), fulcrum_plot::PlotError>(())
//! ```

mod data;
mod render;
mod ticks;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::{BitMapBackend, IntoDrawingArea, SVGBackend};
use plotters::style::FontStyle;

use render::TextMetrics;

/// Smallest accepted figure side, in pixels: below it nothing readable fits.
pub const MIN_SIDE_PX: u32 = 100;
/// Largest accepted figure side, in pixels.
pub const MAX_SIDE_PX: u32 = 10_000;
/// Largest accepted width x height. With [`MAX_SIDE_PX`] this bounds the
/// memory a PNG needs (it is drawn supersampled, then averaged down).
pub const MAX_PIXELS: u64 = 25_000_000;

/// A stack of panels sharing one x axis, drawn top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Centred above the panels; empty for none.
    pub title: String,
    /// Shown once, under the bottom panel; include the unit, e.g. `"time [s]"`.
    pub x_label: String,
    pub panels: Vec<Panel>,
    pub width_px: u32,
    pub height_px: u32,
}

/// One plot area with its own y axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Quantity name, e.g. "q3" or "x error"; the unit is appended as
    /// `" [unit]"` from [`Panel::unit`].
    pub y_label: String,
    pub unit: Unit,
    pub series: Vec<Series>,
    /// Y range in data units (before any [`Unit`] scaling). `None` fits the
    /// data with a small margin; a range with no extent is widened and one
    /// with NaN/Inf ends is ignored.
    pub y_range: Option<(f64, f64)>,
}

/// One line. Points where x or y is NaN or infinite are left out and break
/// the line; a run of a single point is drawn as a dot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Shown in the panel's legend when the panel has more than one series.
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// How a panel's y values are displayed.
#[derive(Debug, Clone, PartialEq)]
pub enum Unit {
    /// Values shown as given; the text is the unit label ("deg", "rad/s"),
    /// empty for none.
    Fixed(String),
    /// Values multiplied by `factor` for display and labelled `label`,
    /// e.g. `{ factor: 1e3, label: "mm" }` for data in metres.
    Scaled { factor: f64, label: String },
    /// Data in the SI unit named here ("m", "N", "rad"); the panel picks the
    /// prefix (f, p, n, µ, m, none, k, M, G, T) that shows its largest value
    /// between 1 and 1000.
    AutoSi(String),
}

impl Default for Unit {
    fn default() -> Self {
        Unit::Fixed(String::new())
    }
}

impl Series {
    pub fn new(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        Series {
            label: label.into(),
            x,
            y,
        }
    }
}

impl Panel {
    /// A panel fitted to its data (`y_range: None`).
    pub fn new(y_label: impl Into<String>, unit: Unit, series: Vec<Series>) -> Self {
        Panel {
            y_label: y_label.into(),
            unit,
            series,
            y_range: None,
        }
    }
}

impl Figure {
    /// A figure 1000 px wide and [`Figure::default_height`] tall.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, panels: Vec<Panel>) -> Self {
        let height_px = Figure::default_height(panels.len());
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            panels,
            width_px: 1000,
            height_px,
        }
    }

    /// Height that gives each of `panels` panels about 130 px of plot at
    /// the default width: enough for three or four y ticks.
    pub fn default_height(panels: usize) -> u32 {
        let h = 100u64 + 150 * panels as u64;
        h.clamp(400, u64::from(MAX_SIDE_PX)) as u32
    }
}

/// Why a figure could not be drawn or written.
#[derive(Debug)]
#[non_exhaustive]
pub enum PlotError {
    /// The figure has no panels.
    NoPanels,
    /// A side is outside [`MIN_SIDE_PX`]..=[`MAX_SIDE_PX`] or the area
    /// exceeds [`MAX_PIXELS`].
    InvalidSize { width: u32, height: u32 },
    /// The size is valid but leaves too little room per panel for text.
    TooSmall {
        width: u32,
        height: u32,
        panels: usize,
    },
    /// A series' x and y have different lengths.
    LengthMismatch {
        panel: usize,
        series: String,
        x_len: usize,
        y_len: usize,
    },
    /// A [`Unit::Scaled`] factor that is zero, NaN or infinite.
    InvalidScale { panel: usize, factor: f64 },
    /// The embedded font could not be loaded (a build problem).
    Font,
    /// The plotting backend reported an error.
    Render {
        format: &'static str,
        message: String,
    },
    /// PNG encoding failed.
    Encode { message: String },
    /// Writing the output file failed.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl fmt::Display for PlotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlotError::NoPanels => write!(f, "figure has no panels"),
            PlotError::InvalidSize { width, height } => write!(
                f,
                "figure size {width}x{height} px is invalid: each side must be \
                 {MIN_SIDE_PX}..={MAX_SIDE_PX} px and the area at most {MAX_PIXELS} px"
            ),
            PlotError::TooSmall {
                width,
                height,
                panels,
            } => write!(
                f,
                "figure size {width}x{height} px is too small for {panels} panel(s)"
            ),
            PlotError::LengthMismatch {
                panel,
                series,
                x_len,
                y_len,
            } => write!(
                f,
                "panel {panel}, series {series:?}: x has {x_len} values but y has {y_len}"
            ),
            PlotError::InvalidScale { panel, factor } => {
                write!(
                    f,
                    "panel {panel}: display scale factor {factor} is not usable"
                )
            }
            PlotError::Font => write!(f, "the embedded DejaVu Sans font could not be loaded"),
            PlotError::Render { format, message } => {
                write!(f, "drawing the {format} failed: {message}")
            }
            PlotError::Encode { message } => write!(f, "encoding the PNG failed: {message}"),
            PlotError::Io { path, source } => {
                write!(f, "writing {}: {source}", path.display())
            }
        }
    }
}

impl std::error::Error for PlotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PlotError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Register the embedded font with plotters once per process; every layout
/// measurement and every PNG glyph comes from it.
fn ensure_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(render::FONT_FAMILY, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

fn validate(fig: &Figure) -> Result<(), PlotError> {
    let (w, h) = (fig.width_px, fig.height_px);
    let side_ok = |v: u32| (MIN_SIDE_PX..=MAX_SIDE_PX).contains(&v);
    if !side_ok(w) || !side_ok(h) || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(PlotError::InvalidSize {
            width: w,
            height: h,
        });
    }
    if fig.panels.is_empty() {
        return Err(PlotError::NoPanels);
    }
    for (i, p) in fig.panels.iter().enumerate() {
        if let Unit::Scaled { factor, .. } = p.unit {
            if !factor.is_finite() || factor == 0.0 {
                return Err(PlotError::InvalidScale { panel: i, factor });
            }
        }
        for s in &p.series {
            if s.x.len() != s.y.len() {
                return Err(PlotError::LengthMismatch {
                    panel: i,
                    series: s.label.clone(),
                    x_len: s.x.len(),
                    y_len: s.y.len(),
                });
            }
        }
    }
    Ok(())
}

/// The figure as an SVG document.
pub fn render_svg(fig: &Figure) -> Result<String, PlotError> {
    validate(fig)?;
    ensure_font()?;
    let mut out = String::new();
    {
        let root =
            SVGBackend::with_string(&mut out, (fig.width_px, fig.height_px)).into_drawing_area();
        render::draw(fig, &root, TextMetrics::Svg, 1.0)?;
    }
    Ok(out)
}

/// Supersampling factor for PNGs: k x k samples per pixel smooth the bitmap
/// backend's aliased lines and its whole-pixel vertices. Larger figures get
/// fewer samples so the scratch buffer stays below ~150 MB. Even factors
/// keep the (even) line widths centred on whole output pixels.
fn supersampling(fig: &Figure) -> u32 {
    let pixels = u64::from(fig.width_px) * u64::from(fig.height_px);
    if pixels <= 3_000_000 {
        4
    } else if pixels <= 12_000_000 {
        2
    } else {
        1
    }
}

/// Average k x k blocks of an RGB image.
fn downsample(src: &[u8], w: usize, h: usize, k: usize) -> Vec<u8> {
    if k == 1 {
        return src.to_vec();
    }
    let (ow, oh) = (w / k, h / k);
    let mut out = vec![0u8; ow * oh * 3];
    let n = (k * k) as u32;
    for oy in 0..oh {
        for ox in 0..ow {
            let mut acc = [0u32; 3];
            for dy in 0..k {
                let row = (oy * k + dy) * w;
                for dx in 0..k {
                    let i = (row + ox * k + dx) * 3;
                    acc[0] += u32::from(src[i]);
                    acc[1] += u32::from(src[i + 1]);
                    acc[2] += u32::from(src[i + 2]);
                }
            }
            let o = (oy * ow + ox) * 3;
            for c in 0..3 {
                out[o + c] = ((acc[c] + n / 2) / n) as u8;
            }
        }
    }
    out
}

/// The figure as PNG file bytes (8-bit RGB, `width_px` x `height_px`).
pub fn render_png(fig: &Figure) -> Result<Vec<u8>, PlotError> {
    validate(fig)?;
    ensure_font()?;
    let k = supersampling(fig);
    let (w, h) = (fig.width_px * k, fig.height_px * k);
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        render::draw(fig, &root, TextMetrics::Bitmap, f64::from(k))?;
    }
    let rgb = downsample(&buf, w as usize, h as usize, k as usize);
    drop(buf);

    let mut png_bytes = Vec::new();
    let encode_err = |e: png::EncodingError| PlotError::Encode {
        message: e.to_string(),
    };
    {
        let mut enc = png::Encoder::new(&mut png_bytes, fig.width_px, fig.height_px);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(encode_err)?;
        writer.write_image_data(&rgb).map_err(encode_err)?;
        writer.finish().map_err(encode_err)?;
    }
    Ok(png_bytes)
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    // Never through a link already at the path (see `fulcrum_types::file`).
    fulcrum_types::file::write_output(path, bytes).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Write the figure as an SVG file (text stays text, in DejaVu Sans or the
/// viewer's sans-serif).
pub fn write_svg(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let svg = render_svg(fig)?;
    write_file(path, svg.as_bytes())
}

/// Write the figure as a PNG file of exactly `width_px` x `height_px`.
pub fn write_png(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let png = render_png(fig)?;
    write_file(path, &png)
}
