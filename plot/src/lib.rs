//! `plot` owns the charts people look at instead of CSV files: interaction-rate curves of
//! collection runs and loss curves of collection and offline training, drawn once and written
//! as PNG files or as SVG text (the dashboard's charts), from the same code. Text is drawn with plotters' pure-Rust
//! `ab_glyph` renderer from a system TrueType font (Debian's `fonts-dejavu-core`, installed by
//! `scripts/setup.sh`), so there is no fontconfig/freetype dependency.

pub mod stats;

use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Plotting failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No usable font was found.
    #[error(
        "no TrueType font found (looked for {0}); install one: apt-get install fonts-dejavu-core"
    )]
    NoFont(String),
    /// Drawing or encoding failed.
    #[error("could not draw {path}: {message}")]
    Draw {
        /// The output file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// Fonts tried in order; `BEED_FONT` overrides.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

fn ensure_font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut paths: Vec<String> = std::env::var("BEED_FONT").into_iter().collect();
        paths.extend(FONT_PATHS.iter().map(|s| s.to_string()));
        for p in &paths {
            if let Ok(bytes) = std::fs::read(p) {
                // plotters keeps fonts for the life of the process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(paths.join(", "))
    })
    .clone()
    .map_err(PlotError::NoFont)
}

/// One named line of `(x, y)` points.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points in x order.
    pub points: Vec<(f64, f64)>,
}

/// A line chart.
#[derive(Default)]
pub struct Chart<'a> {
    /// Title at the top.
    pub title: &'a str,
    /// X-axis label.
    pub x_label: &'a str,
    /// Y-axis label.
    pub y_label: &'a str,
    /// Fixed y range, or `None` to fit the data.
    pub y_range: Option<(f64, f64)>,
    /// Log-scale y (for losses).
    pub log_y: bool,
    /// The x axis counts things (episodes, steps): integer tick labels.
    pub integer_x: bool,
    /// Vertical dashed lines with a label at their top (e.g. where a curriculum steps).
    pub markers: &'a [(f64, String)],
}

/// Whether values spanning `lo..hi` (positive) read better on a log axis: more than two
/// decades.
pub fn spans_decades(lo: f64, hi: f64) -> bool {
    lo > 0.0 && hi / lo > 100.0
}

/// Draws `series` as a 900×540 PNG at `path`.
pub fn line_chart(path: &Path, chart: &Chart, series: &[Series]) -> Result<(), PlotError> {
    line_chart_with_bands(path, chart, series, &[])
}

/// [`line_chart`] with a shaded band `(x, low, high)` behind each series: `bands[i]` goes with
/// `series[i]` (empty or missing: no band), in the series' colour.
pub fn line_chart_with_bands(
    path: &Path,
    chart: &Chart,
    series: &[Series],
    bands: &[Vec<(f64, f64, f64)>],
) -> Result<(), PlotError> {
    ensure_font()?;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    draw(root, chart, series, bands).map_err(|message| PlotError::Draw {
        path: path.display().to_string(),
        message,
    })
}

/// The same chart as [`line_chart_with_bands`], as SVG text.
pub fn svg_chart(
    chart: &Chart,
    series: &[Series],
    bands: &[Vec<(f64, f64, f64)>],
) -> Result<String, PlotError> {
    ensure_font()?;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
        draw(root, chart, series, bands).map_err(|message| PlotError::Draw {
            path: format!("{} (svg)", chart.title),
            message,
        })?;
    }
    Ok(out)
}

/// Pixels of every chart.
const SIZE: (u32, u32) = (900, 540);

const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Draws the chart on any plotters backend.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    chart: &Chart,
    series: &[Series],
    bands: &[Vec<(f64, f64, f64)>],
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let ok_y = |y: f64| y.is_finite() && (!chart.log_y || y > 0.0);
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts.filter(|(x, y)| x.is_finite() && ok_y(*y)) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for &(x, lo, hi) in bands.iter().flatten() {
        if x.is_finite() && ok_y(lo) && hi.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(lo), y1.max(hi));
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        if chart.log_y {
            (y0, y1) = (0.1, 1.0);
        }
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if let Some((a, b)) = chart.y_range {
        (y0, y1) = (a, b);
    } else if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    root.fill(&WHITE).map_err(|e| err(&e))?;
    // Integer axes get at most one label per unit, so small ranges never read "1, 1, 2".
    let x_labels = if chart.integer_x {
        ((x1 - x0).floor() as usize + 1).clamp(2, 10)
    } else {
        10
    };
    macro_rules! draw_in {
        ($ctx:expr, $y_lo:expr, $y_hi:expr) => {{
            let mut ctx = $ctx;
            // Log axes get scientific tick labels (plotters prints raw floats otherwise).
            let y_fmt = |y: &f64| {
                if chart.log_y {
                    format!("{y:.1e}")
                } else {
                    format!("{y:.2}")
                }
            };
            let x_fmt = |x: &f64| {
                if chart.integer_x {
                    format!("{}", x.round() as i64)
                } else {
                    format!("{x}")
                }
            };
            // Labels sized to stay legible when a page shows the chart at half its width.
            ctx.configure_mesh()
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 16))
                .x_desc(chart.x_label)
                .y_desc(chart.y_label)
                .x_labels(x_labels)
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .draw()
                .map_err(|e| err(&e))?;
            for (i, band) in bands.iter().enumerate().filter(|(_, b)| b.len() >= 2) {
                let c = COLORS[i % COLORS.len()];
                let b: Vec<_> = band.iter().filter(|p| ok_y(p.1) && ok_y(p.2)).collect();
                let mut outline: Vec<(f64, f64)> = b.iter().map(|p| (p.0, p.2)).collect();
                outline.extend(b.iter().rev().map(|p| (p.0, p.1)));
                ctx.draw_series(std::iter::once(Polygon::new(outline, c.mix(0.2).filled())))
                    .map_err(|e| err(&e))?;
            }
            for (x, label) in chart.markers {
                let grey = RGBColor(110, 110, 110);
                let dashes = (0..40).filter(|i| i % 2 == 0).map(|i| {
                    let f = |k: f64| $y_lo * ($y_hi / $y_lo).powf(k);
                    let lin = |k: f64| $y_lo + ($y_hi - $y_lo) * k;
                    let at = |k: f64| if chart.log_y { f(k) } else { lin(k) };
                    PathElement::new(
                        vec![(*x, at(i as f64 / 40.0)), (*x, at((i + 1) as f64 / 40.0))],
                        grey.stroke_width(1),
                    )
                });
                ctx.draw_series(dashes).map_err(|e| err(&e))?;
                let top = if chart.log_y {
                    $y_hi / 1.15
                } else {
                    $y_hi - ($y_hi - $y_lo) * 0.03
                };
                ctx.draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (*x, top),
                    ("sans-serif", 13).into_font().color(&grey),
                )))
                .map_err(|e| err(&e))?;
            }
            for (i, s) in series.iter().enumerate() {
                let c = COLORS[i % COLORS.len()];
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && ok_y(*y))
                    .collect();
                // A lone point draws no line: mark it.
                if let [p] = pts[..] {
                    ctx.draw_series(std::iter::once(Circle::new(p, 4, c.filled())))
                        .map_err(|e| err(&e))?;
                }
                ctx.draw_series(LineSeries::new(pts, c.stroke_width(2)))
                    .map_err(|e| err(&e))?
                    .label(s.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
            }
            ctx.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .label_font(("sans-serif", 15))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }};
    }
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(chart.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(76);
    if chart.log_y {
        let (lo, hi) = (y0.max(1e-12), y1.max(y0 * 10.0));
        let ctx = builder
            .build_cartesian_2d(x0..x1, (lo..hi).log_scale())
            .map_err(|e| err(&e))?;
        draw_in!(ctx, lo, hi);
    } else {
        let ctx = builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        draw_in!(ctx, y0, y1);
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Rolling mean over the last `window` values (fewer at the start), as `(index + 1, mean)`.
pub fn rolling_mean(values: &[f64], window: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        let n = (i + 1).min(window);
        out.push(((i + 1) as f64, sum / n as f64));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rolling_mean_matches_a_direct_computation() {
        let v: Vec<f64> = (0..10).map(|i| (i % 3) as f64).collect();
        let r = rolling_mean(&v, 4);
        for (i, &(x, m)) in r.iter().enumerate() {
            let lo = i.saturating_sub(3);
            let direct = v[lo..=i].iter().sum::<f64>() / (i - lo + 1) as f64;
            assert_eq!(x, (i + 1) as f64);
            assert!((m - direct).abs() < 1e-12);
        }
    }

    #[test]
    fn writes_a_png_with_lines_and_text() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let s = Series {
            label: "bee".into(),
            points: rolling_mean(&[0.0, 1.0, 1.0, 0.0, 1.0], 2),
        };
        line_chart(
            &p,
            &Chart {
                title: "interaction",
                x_label: "episode",
                y_label: "rate",
                y_range: Some((0.0, 1.0)),
                ..Default::default()
            },
            &[s],
        )
        .unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (900, 540));
        // Not a blank canvas: the line colour appears.
        let blue = buf.chunks(3).filter(|p| p[0] < 60 && p[2] > 150).count();
        assert!(blue > 100, "line pixels: {blue}");
    }

    #[test]
    fn bands_are_shaded_behind_their_series() {
        let dir = tempfile::tempdir().unwrap();
        let (plain, banded) = (dir.path().join("a.png"), dir.path().join("b.png"));
        let s = || Series {
            label: "bee".into(),
            points: vec![(0.0, 0.5), (10.0, 0.5)],
        };
        let chart = Chart {
            title: "t",
            x_label: "x",
            y_label: "y",
            y_range: Some((0.0, 1.0)),
            ..Default::default()
        };
        line_chart(&plain, &chart, &[s()]).unwrap();
        let band = vec![(0.0, 0.2, 0.8), (10.0, 0.2, 0.8)];
        line_chart_with_bands(&banded, &chart, &[s()], &[band]).unwrap();
        // The band is the series' blue mixed into white: light blue pixels.
        let light_blue = |p: &Path| {
            let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
            let mut r = dec.read_info().unwrap();
            let mut buf = vec![0; r.output_buffer_size()];
            r.next_frame(&mut buf).unwrap();
            buf.chunks(3)
                .filter(|p| p[2] > 230 && p[0] > 190 && p[0] < 225 && p[1] > 215 && p[1] < 240)
                .count()
        };
        let (a, b) = (light_blue(&plain), light_blue(&banded));
        assert!(b > a + 50_000, "band pixels: {a} without, {b} with");
    }

    #[test]
    fn svg_has_integer_episode_ticks_markers_and_a_log_axis() {
        let s = Series {
            label: "vae".into(),
            points: vec![(1.0, 1000.0), (2.0, 50.0), (3.0, 4.0), (4.0, 0.5)],
        };
        assert!(spans_decades(0.5, 1000.0) && !spans_decades(0.5, 20.0));
        let markers = [(2.5, "horizon 4".to_string())];
        let svg = svg_chart(
            &Chart {
                title: "losses",
                x_label: "episode",
                y_label: "loss",
                log_y: true,
                integer_x: true,
                markers: &markers,
                ..Default::default()
            },
            &[s],
            &[],
        )
        .unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
        // plotters' SVG puts each text on its own line inside <text>…</text>.
        let ticks: Vec<&str> = svg
            .split("<text")
            .filter_map(|t| Some(t.split('>').nth(1)?.split('<').next()?.trim()))
            .collect();
        assert!(
            ticks.contains(&"horizon 4"),
            "marker label missing: {ticks:?}"
        );
        assert!(ticks.contains(&"vae"), "legend missing: {ticks:?}");
        // The series is drawn in the first colour.
        assert!(svg.contains(r##"stroke="#1F77B4" stroke-width="2" points="##));
        assert!(ticks.contains(&"2") && ticks.contains(&"3"), "{ticks:?}");
        assert!(
            !ticks.iter().any(|t| *t == "2.0" || *t == "2.5"),
            "{ticks:?}"
        );
        // Scientific labels on the log axis.
        assert!(
            ticks.iter().any(|t| t.contains("e2") || t.contains("e3")),
            "{ticks:?}"
        );
    }
}
