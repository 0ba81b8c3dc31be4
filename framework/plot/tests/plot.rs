//! End-to-end tests: figures written to disk, read back, and checked.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use fulcrum_plot::{
    render_png, render_svg, write_png, write_svg, Figure, Panel, PlotError, Series, Unit,
};

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let dir = std::env::temp_dir().join(format!(
            "fulcrum-plot-test-{}-{}-{}-{}",
            std::process::id(),
            tag,
            nanos,
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn time(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|i| i as f64 * dt).collect()
}

/// Width and height from the IHDR chunk, which must come first.
fn png_ihdr_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG magic");
    assert_eq!(&bytes[12..16], b"IHDR", "IHDR must be the first chunk");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

/// Decode fully, proving the file is a valid PNG; returns (w, h, rgb).
fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(bytes);
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn joints_and_drift() -> Figure {
    let t = time(1000, 0.01);
    let mut panels: Vec<Panel> = (1..=4)
        .map(|j| {
            let y = t
                .iter()
                .map(|t| 350.0 * (t * j as f64).sin())
                .collect::<Vec<_>>();
            Panel::new(
                format!("q{j}"),
                Unit::Fixed("deg".into()),
                vec![Series::new(format!("q{j}"), t.clone(), y)],
            )
        })
        .collect();
    let ex: Vec<f64> = t.iter().map(|t| 3e-9 * t.sin()).collect();
    let ey: Vec<f64> = t.iter().map(|t| 2e-9 * t.cos()).collect();
    let ez: Vec<f64> = t.iter().map(|t| 1e-9 * t / 10.0).collect();
    panels.push(Panel::new(
        "RCM drift",
        Unit::AutoSi("m".into()),
        vec![
            Series::new("drift x", t.clone(), ex),
            Series::new("drift y", t.clone(), ey),
            Series::new("drift z", t.clone(), ez),
        ],
    ));
    let mut fig = Figure::new("Run & <check>", "time [s]", panels);
    fig.width_px = 900;
    fig.height_px = 1000;
    fig
}

#[test]
fn writes_svg_and_png_of_a_multi_panel_figure() {
    let dir = TempDir::new("multi");
    let fig = joints_and_drift();
    let svg_path = dir.0.join("fig.svg");
    let png_path = dir.0.join("fig.png");
    write_svg(&fig, &svg_path).expect("svg");
    write_png(&fig, &png_path).expect("png");

    let svg = std::fs::read_to_string(&svg_path).expect("read svg");
    assert!(svg.starts_with("<svg"), "{}", &svg[..40.min(svg.len())]);
    assert!(svg.contains(r#"width="900""#) && svg.contains(r#"height="1000""#));
    // Labels, with units, and XML-escaped title.
    for needle in [
        "Run &amp; &lt;check&gt;",
        "time [s]",
        "q1 [deg]",
        "q4 [deg]",
        // 3e-9 m peaks: the auto unit is nanometres.
        "RCM drift [nm]",
        // Legend for the three-series panel only.
        "drift x",
        "drift y",
        "drift z",
    ] {
        assert!(svg.contains(needle), "SVG lacks {needle:?}");
    }
    // plotters writes each text as ">\nTEXT\n</text>". Single-series panels
    // get no legend: "q1" appears only inside "q1 [deg]".
    assert!(svg.contains(">\ndrift x\n</text>"));
    assert!(!svg.contains(">\nq1\n</text>"));
    // ±350 deg data gets signed hundreds as tick labels, with a real minus.
    assert!(svg.contains("\u{2212}200") || svg.contains("\u{2212}300"));

    let bytes = std::fs::read(&png_path).expect("read png");
    assert_eq!(png_ihdr_size(&bytes), (900, 1000));
    let (w, h, rgb) = decode_png(&bytes);
    assert_eq!((w, h), (900, 1000));
    assert_eq!(rgb.len(), 900 * 1000 * 3);
    // Not blank: text, frames and lines leave dark and coloured pixels.
    let dark = rgb.chunks(3).filter(|p| p.iter().all(|&c| c < 80)).count();
    let blue = rgb
        .chunks(3)
        .filter(|p| p[2] > 150 && p[0] < 80 && p[1] < 160)
        .count();
    assert!(dark > 1000, "only {dark} dark pixels");
    assert!(blue > 1000, "only {blue} blue pixels");
}

#[test]
fn png_text_is_drawn_with_the_embedded_font() {
    // The same figure with and without a title differs in the title band:
    // the glyphs are really rasterised, not silently dropped for lack of a
    // system font.
    let t = time(10, 1.0);
    let panel = || {
        Panel::new(
            "y",
            Unit::default(),
            vec![Series::new("a", t.clone(), t.clone())],
        )
    };
    let mut with = Figure::new("A TITLE", "", vec![panel()]);
    with.width_px = 400;
    with.height_px = 300;
    let mut without = with.clone();
    without.title.clear();
    let (_, _, a) = decode_png(&render_png(&with).unwrap());
    let (_, _, b) = decode_png(&render_png(&without).unwrap());
    // Rows above the first drawn row of the untitled figure hold only the
    // title in the titled one.
    let row_bytes = 400 * 3;
    let first_ink = b
        .chunks(row_bytes)
        .position(|row| row.iter().any(|&c| c < 200))
        .expect("untitled figure has ink");
    assert!(first_ink > 5, "untitled figure starts at row {first_ink}");
    let dark = a[..first_ink * row_bytes]
        .chunks(3)
        .filter(|p| p[0] < 100)
        .count();
    assert!(dark > 30, "title not rendered ({dark} dark pixels)");
}

#[test]
fn tiny_values_get_readable_tick_labels() {
    let t = time(100, 0.1);
    let y: Vec<f64> = t.iter().map(|t| 1e-12 + 2e-12 * t).collect();
    let fig = Figure::new(
        "",
        "t",
        vec![
            Panel::new(
                "raw",
                Unit::Fixed("m".into()),
                vec![Series::new("e", t.clone(), y.clone())],
            ),
            Panel::new(
                "auto",
                Unit::AutoSi("m".into()),
                vec![Series::new("e", t.clone(), y.clone())],
            ),
            Panel::new(
                "scaled",
                Unit::Scaled {
                    factor: 1e12,
                    label: "pm".into(),
                },
                vec![Series::new("e", t.clone(), y)],
            ),
        ],
    );
    let svg = render_svg(&fig).unwrap();
    assert!(
        svg.contains("×10⁻¹¹") || svg.contains("×10⁻¹²"),
        "raw metres use powers of ten"
    );
    assert!(svg.contains("auto [pm]"));
    assert!(svg.contains("scaled [pm]"));
    // Picometre labels are plain numbers such as 5 or 10 or 15.
    assert!(svg.contains(">\n10\n<") || svg.contains(">\n5\n<") || svg.contains(">\n15\n<"));
}

fn degenerate_figure() -> Figure {
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let t = time(50, 0.1);
    let panels = vec![
        Panel::new(
            "constant",
            Unit::Fixed("deg".into()),
            vec![Series::new("c", t.clone(), vec![42.0; 50])],
        ),
        Panel::new(
            "zero",
            Unit::AutoSi("m".into()),
            vec![Series::new("z", t.clone(), vec![0.0; 50])],
        ),
        Panel::new(
            "gaps",
            Unit::default(),
            vec![Series::new(
                "g",
                t.clone(),
                (0..50)
                    .map(|i| match i % 7 {
                        0 => nan,
                        3 => inf,
                        5 => -inf,
                        _ => i as f64,
                    })
                    .collect(),
            )],
        ),
        Panel::new(
            "empty and single",
            Unit::default(),
            vec![
                Series::new("empty", vec![], vec![]),
                Series::new("single", vec![2.0], vec![3.0]),
                Series::new("all nan", vec![nan, 1.0], vec![1.0, nan]),
            ],
        ),
        Panel::new("no series", Unit::default(), vec![]),
        Panel {
            y_label: "reversed range".into(),
            unit: Unit::default(),
            series: vec![Series::new("r", t.clone(), t.clone())],
            y_range: Some((10.0, -10.0)),
        },
        Panel {
            y_label: "empty range".into(),
            unit: Unit::default(),
            series: vec![Series::new("r", t.clone(), t.clone())],
            y_range: Some((1.0, 1.0)),
        },
        Panel {
            y_label: "nan range".into(),
            unit: Unit::AutoSi("m".into()),
            series: vec![Series::new("r", t.clone(), t.clone())],
            y_range: Some((nan, 1.0)),
        },
        Panel::new(
            "extremes",
            Unit::default(),
            vec![Series::new(
                "e",
                vec![0.0, 1.0, 2.0],
                vec![1e308, -1e300, 1e-300],
            )],
        ),
    ];
    let mut fig = Figure::new("degenerate", "time [s]", panels);
    fig.height_px = 1400;
    fig
}

#[test]
fn degenerate_data_renders_without_panicking() {
    let fig = degenerate_figure();
    let svg = render_svg(&fig).expect("svg");
    for label in [
        "constant [deg]",
        "zero [m]",
        "gaps",
        "no series",
        "reversed range",
    ] {
        assert!(svg.contains(label), "SVG lacks {label:?}");
    }
    let png = render_png(&fig).expect("png");
    assert_eq!(png_ihdr_size(&png), (fig.width_px, fig.height_px));
    decode_png(&png);
}

/// The elements of an SVG drawn in `colour` (`#RRGGBB`, as plotters writes it).
fn in_colour<'a>(svg: &'a str, colour: &str) -> Vec<&'a str> {
    svg.lines()
        .filter(|l| {
            l.contains(&format!("stroke=\"{colour}\"")) || l.contains(&format!("fill=\"{colour}\""))
        })
        .collect()
}

/// The number after `key="` in an SVG element.
fn attr(el: &str, key: &str) -> f64 {
    let at = el
        .find(&format!(" {key}=\""))
        .unwrap_or_else(|| panic!("no {key} in {el}"))
        + key.len()
        + 3;
    el[at..].split('"').next().unwrap().parse().unwrap()
}

/// The points of a polyline element.
fn points(el: &str) -> Vec<(f64, f64)> {
    let at = el.find("points=\"").expect("points") + 8;
    el[at..]
        .split('"')
        .next()
        .unwrap()
        .split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect()
}

/// The panel frame of a one-panel SVG: (x0, y0, x1, y1).
fn frame(svg: &str) -> (f64, f64, f64, f64) {
    let el = svg
        .lines()
        .find(|l| l.starts_with("<rect") && l.contains("stroke=\"#303030\""))
        .expect("a panel frame");
    let (x, y) = (attr(el, "x"), attr(el, "y"));
    (x, y, x + attr(el, "width"), y + attr(el, "height"))
}

/// Pixels of the first series colour (#1f77b4, anti-aliasing towards white allowed).
fn series_pixels(png: &[u8]) -> usize {
    let (_, _, rgb) = decode_png(png);
    rgb.chunks_exact(3)
        .filter(|p| {
            let (r, g, b) = (p[0] as i32, p[1] as i32, p[2] as i32);
            b > r + 40 && b > g + 20
        })
        .count()
}

const SERIES: &str = "#1F77B4";

#[test]
fn one_point_figures_and_constant_time_render() {
    // One point: drawn as a marker at the centre of its panel (its x and y ranges are
    // widened around it), in the SVG and the PNG.
    let single = Figure::new(
        "",
        "t",
        vec![Panel::new(
            "y",
            Unit::default(),
            vec![Series::new("p", vec![5.0], vec![1e-12])],
        )],
    );
    let svg = render_svg(&single).unwrap();
    let drawn = in_colour(&svg, SERIES);
    assert_eq!(drawn.len(), 1, "{drawn:?}");
    assert!(drawn[0].starts_with("<circle"), "{}", drawn[0]);
    let (x0, y0, x1, y1) = frame(&svg);
    let (cx, cy) = (attr(drawn[0], "cx"), attr(drawn[0], "cy"));
    assert!(
        (cx - 0.5 * (x0 + x1)).abs() <= 1.0 && (cy - 0.5 * (y0 + y1)).abs() <= 1.0,
        "the point at ({cx}, {cy}), the panel ({x0}, {y0})-({x1}, {y1})"
    );
    assert!(
        series_pixels(&render_png(&single).unwrap()) > 0,
        "no point in the PNG"
    );

    // Nothing finite to draw: the panel and its axes, no series, no error.
    let all_nan = Figure::new(
        "",
        "t",
        vec![Panel::new(
            "y",
            Unit::AutoSi("m".into()),
            vec![Series::new("p", vec![f64::NAN; 3], vec![1.0; 3])],
        )],
    );
    let svg = render_svg(&all_nan).unwrap();
    assert!(in_colour(&svg, SERIES).is_empty(), "a NaN series was drawn");
    frame(&svg);
    assert_eq!(series_pixels(&render_png(&all_nan).unwrap()), 0);

    // Every sample at one time: a vertical line at the panel's centre, from the lowest to
    // the highest value, inside the panel.
    let same_time = Figure::new(
        "",
        "t",
        vec![Panel::new(
            "y",
            Unit::default(),
            vec![Series::new("p", vec![1.0; 4], vec![1.0, 2.0, 3.0, 4.0])],
        )],
    );
    let svg = render_svg(&same_time).unwrap();
    let drawn = in_colour(&svg, SERIES);
    assert_eq!(drawn.len(), 1, "{drawn:?}");
    let pts = points(drawn[0]);
    let (x0, y0, x1, y1) = frame(&svg);
    assert_eq!(pts.len(), 4, "{pts:?}");
    for &(x, y) in &pts {
        assert!((x - 0.5 * (x0 + x1)).abs() <= 1.0, "{pts:?}");
        assert!(y > y0 && y < y1, "{pts:?} outside ({y0}, {y1})");
    }
    // Higher values higher up (SVG y grows downwards), and the line spans most of the panel.
    assert!(pts.windows(2).all(|w| w[1].1 < w[0].1), "{pts:?}");
    assert!(pts[0].1 - pts[3].1 > 0.5 * (y1 - y0), "{pts:?}");
    assert!(series_pixels(&render_png(&same_time).unwrap()) > 0);
}

/// The text elements of an SVG: (attributes, text).
fn texts(svg: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        rest = &rest[i..];
        let open_end = rest.find('>').unwrap();
        let close = rest.find("</text>").unwrap();
        out.push((
            rest[..open_end].to_string(),
            rest[open_end + 1..close].trim().to_string(),
        ));
        rest = &rest[close..];
    }
    out
}

#[test]
fn crowded_legends_and_long_labels_fit() {
    let t = time(20, 1.0);
    let series = (0..14)
        .map(|i| {
            Series::new(
                format!("series number {i}"),
                t.clone(),
                t.iter().map(|v| v * i as f64).collect(),
            )
        })
        .collect();
    let long = "a very long y label that could never fit next to a short panel [unit]";
    let mut fig = Figure::new(
        "A title that is long enough to need shrinking when the figure is narrow, really long",
        "time [s]",
        vec![
            Panel::new(long, Unit::default(), series),
            Panel::new(
                "b",
                Unit::default(),
                vec![Series::new("b", t.clone(), t.clone())],
            ),
        ],
    );
    fig.width_px = 500;
    fig.height_px = 400;
    let svg = render_svg(&fig).unwrap();
    let texts = texts(&svg);
    let size = |a: &str| attr(a, "font-size");
    let label_em = size(&texts.iter().find(|(_, t)| t == "time [s]").unwrap().0);
    // Every series has its legend entry, shortened with an ellipsis to fit the legend's
    // share of the width, in columns that start inside the figure.
    let legend: Vec<&(String, String)> = texts
        .iter()
        .filter(|(_, t)| t.starts_with("series"))
        .collect();
    assert_eq!(legend.len(), 14, "{legend:?}");
    for (a, t) in &legend {
        assert!(t.ends_with('…'), "legend entry {t:?} not shortened");
        assert!(attr(a, "x") < 0.95 * fig.width_px as f64, "{a}");
    }
    // The long y label is shrunk (to 0.6 of the label size at most) and cut to the panel.
    let (a, y) = texts
        .iter()
        .find(|(_, t)| t.starts_with("a very long"))
        .unwrap();
    assert!(y.ends_with('…') && y.len() < long.len(), "{y:?}");
    let em = size(a);
    assert!(
        em < label_em && em >= 0.6 * label_em - 1e-9,
        "y label at {em} px"
    );
    // The plot keeps most of the width beside the legend (at most ~30 % for the legend).
    let (x0, _, x1, _) = frame(&svg);
    assert!(x1 - x0 > 0.5 * fig.width_px as f64, "plot area {x0}..{x1}");
    // In the PNG, nothing is drawn in the outer margin: every label and legend entry fits
    // inside the figure.
    let (w, h, rgb) = decode_png(&render_png(&fig).unwrap());
    assert_eq!((w, h), (fig.width_px, fig.height_px));
    let ink = |x: u32, y: u32| {
        let i = 3 * (y * w + x) as usize;
        u32::from(rgb[i]) + u32::from(rgb[i + 1]) + u32::from(rgb[i + 2]) < 600
    };
    let margin = 4;
    let outside = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| x < margin || x >= w - margin || y < margin || y >= h - margin)
        .filter(|&(x, y)| ink(x, y))
        .count();
    assert_eq!(
        outside, 0,
        "{outside} pixels drawn in the figure's outer {margin} px"
    );
}

#[test]
fn dense_data_is_thinned_in_svg() {
    let n = 200_000;
    let t = time(n, 1e-3);
    let y: Vec<f64> = t.iter().map(|t| (t * 50.0).sin()).collect();
    let fig = Figure::new(
        "",
        "t",
        vec![Panel::new(
            "y",
            Unit::default(),
            vec![Series::new("s", t, y)],
        )],
    );
    let svg = render_svg(&fig).unwrap();
    assert!(svg.len() < 400_000, "SVG is {} bytes", svg.len());
}

#[test]
fn errors_carry_their_data() {
    let t = time(3, 1.0);
    let ok_panel = || {
        Panel::new(
            "y",
            Unit::default(),
            vec![Series::new("s", t.clone(), t.clone())],
        )
    };

    let empty = Figure::new("", "", vec![]);
    assert!(matches!(render_svg(&empty), Err(PlotError::NoPanels)));

    let mut tiny = Figure::new("", "", vec![ok_panel()]);
    tiny.width_px = 0;
    match render_png(&tiny) {
        Err(PlotError::InvalidSize { width: 0, height }) => assert_eq!(height, tiny.height_px),
        other => panic!("{other:?}"),
    }
    let mut huge = Figure::new("", "", vec![ok_panel()]);
    huge.width_px = 10_000;
    huge.height_px = 10_000;
    assert!(matches!(
        render_png(&huge),
        Err(PlotError::InvalidSize { .. })
    ));

    let mut crowded = Figure::new("", "", (0..20).map(|_| ok_panel()).collect());
    crowded.height_px = 200;
    match render_svg(&crowded) {
        Err(e @ PlotError::TooSmall { panels: 20, .. }) => {
            assert!(e.to_string().contains("20 panel"))
        }
        other => panic!("{other:?}"),
    }

    let mismatched = Figure::new(
        "",
        "",
        vec![
            ok_panel(),
            Panel::new(
                "y",
                Unit::default(),
                vec![Series::new("bad", vec![1.0, 2.0], vec![1.0])],
            ),
        ],
    );
    match render_svg(&mismatched) {
        Err(
            e @ PlotError::LengthMismatch {
                panel: 1,
                x_len: 2,
                y_len: 1,
                ..
            },
        ) => assert!(e.to_string().contains("\"bad\"")),
        other => panic!("{other:?}"),
    }

    let bad_scale = Figure::new(
        "",
        "",
        vec![Panel::new(
            "y",
            Unit::Scaled {
                factor: f64::NAN,
                label: "x".into(),
            },
            vec![],
        )],
    );
    assert!(matches!(
        render_svg(&bad_scale),
        Err(PlotError::InvalidScale { panel: 0, .. })
    ));

    let dir = TempDir::new("io");
    let path = dir.0.join("missing-dir").join("f.png");
    match write_png(&Figure::new("", "", vec![ok_panel()]), &path) {
        Err(e @ PlotError::Io { .. }) => {
            assert!(e.to_string().contains("missing-dir"));
            assert!(std::error::Error::source(&e).is_some());
            if let PlotError::Io { path: p, .. } = &e {
                assert_eq!(p, &path);
            }
        }
        other => panic!("{other:?}"),
    }
}

/// Dense data that jumps up and down every sample (encoder quantization in a servo run's
/// drift plot) must stay inside its panel: thick polylines joined with miters used to draw
/// spikes far above and below it at every reversal.
#[test]
fn reversals_of_dense_data_draw_no_spikes_outside_the_panel() {
    let n = 9000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
    let y: Vec<f64> = (0..n)
        .map(|i| if (i * 7919) % 3 == 0 { -8.28e-12 } else { 0.0 })
        .collect();
    let fig = Figure::new(
        "",
        "time [s]",
        vec![Panel::new(
            "x",
            Unit::AutoSi("m".into()),
            vec![Series::new("x", t, y)],
        )],
    );
    let (w, h, rgb) = decode_png(&render_png(&fig).unwrap());
    // The series colour (#1f77b4, allowing for anti-aliasing towards white) in the top
    // rows of the image, above the panel frame.
    let blue = |x: u32, y: u32| {
        let i = 3 * (y * w + x) as usize;
        let (r, g, b) = (rgb[i] as i32, rgb[i + 1] as i32, rgb[i + 2] as i32);
        b > r + 40 && b > g + 20
    };
    let top_band = (0..(h / 20)).flat_map(|y| (0..w).map(move |x| (x, y)));
    let spikes = top_band.filter(|&(x, y)| blue(x, y)).count();
    assert_eq!(spikes, 0, "{spikes} series pixels above the panel");
}
