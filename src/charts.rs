//! Charts drawn with `plotters` into PNG and SVG: one font (DejaVu Sans, shipped in
//! `assets/fonts/`), one colour per strategy that stays the same across charts.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

/// What drawing into a plotters area returns.
pub type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Something drawn onto a plotters area, whatever the backend (bitmap or SVG).
pub trait Drawing {
    /// Draws onto `root` (already white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

/// Fills `root` white, draws `d` and presents it.
fn paint<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, d: &impl Drawing) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE)
        .map_err(|e| anyhow!("cannot draw ({e})"))?;
    d.draw(&root).map_err(|e| anyhow!("cannot draw ({e})"))?;
    root.present().map_err(|e| anyhow!("cannot draw ({e})"))
}

/// Draws `d` into an RGB buffer of `size` (px).
pub fn draw_rgb(d: &impl Drawing, size: (u32, u32)) -> Result<image::RgbImage> {
    let mut buf = vec![255u8; (size.0 * size.1 * 3) as usize];
    paint(
        BitMapBackend::with_buffer(&mut buf, size).into_drawing_area(),
        d,
    )?;
    Ok(image::RgbImage::from_raw(size.0, size.1, buf).expect("buffer of the image's size"))
}

/// Draws `d` as a PNG of `size` (px) at `path`.
pub fn write_png(d: &impl Drawing, size: (u32, u32), path: &Path) -> Result<()> {
    draw_rgb(d, size)
        .map_err(|e| anyhow!("{}: {e}", path.display()))?
        .save(path)
        .map_err(|e| anyhow!("{}: cannot write ({e})", path.display()))
}

/// Draws `d` as an SVG of `size` (px) at `path`.
pub fn write_svg(d: &impl Drawing, size: (u32, u32), path: &Path) -> Result<()> {
    let mut text = String::new();
    paint(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        d,
    )
    .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    std::fs::write(path, text).map_err(|e| anyhow!("{}: cannot write ({e})", path.display()))
}

/// DejaVu Sans (Bitstream Vera licence, `assets/fonts/LICENSE-DejaVu.txt`).
const FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// Registers the font as plotters' `sans-serif` once per process.
pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; a failure would show as missing text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The colour of a strategy label: a fixed table for the built-ins, a hash of the label for
/// the rest, so a strategy has one colour in every chart.
pub fn strategy_colour(label: &str) -> RGBColor {
    const BUILTIN: [(&str, RGBColor); 12] = [
        ("oracle", RGBColor(120, 120, 120)),
        ("random", RGBColor(170, 170, 170)),
        ("fbe", RGBColor(31, 119, 180)),
        ("fbe_verify", RGBColor(23, 190, 207)),
        ("vlfm", RGBColor(255, 127, 14)),
        ("chain_of_search", RGBColor(44, 160, 44)),
        ("l3mvn", RGBColor(214, 39, 40)),
        ("hule_nav", RGBColor(148, 103, 189)),
        ("topv_nav", RGBColor(140, 86, 75)),
        ("stubborn", RGBColor(227, 119, 194)),
        ("peanut", RGBColor(188, 189, 34)),
        ("peanut_llm", RGBColor(90, 90, 20)),
    ];
    if let Some((_, c)) = BUILTIN.iter().find(|(n, _)| *n == label) {
        return *c;
    }
    let h = crate::runner::stable_hash(&[label.as_bytes()]);
    RGBColor(
        40 + (h % 180) as u8,
        40 + ((h >> 8) % 180) as u8,
        40 + ((h >> 16) % 180) as u8,
    )
}

/// The colour of a strategy in run `run` of several compared: the strategy's own for the
/// first run, mixed towards white for later ones.
pub fn run_shade(label: &str, run: usize) -> RGBColor {
    let c = strategy_colour(label);
    let t = (0.45 * run as f64).min(0.8);
    let mix = |v: u8| (v as f64 + (255.0 - v as f64) * t).round() as u8;
    RGBColor(mix(c.0), mix(c.1), mix(c.2))
}

/// An axis number with at most three decimals and no trailing zeros (`20`, `0.05`).
pub(crate) fn trim_number(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// One line of a chart: a label and (x, y, y_lo, y_hi) points.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Strategy label, which picks the colour.
    pub strategy: String,
    /// Dashed (a second run of the same strategy) rather than solid.
    pub dashed: bool,
    /// Points with their 95 % interval (lo = hi: no interval bar).
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// A line chart with interval bars, one line per series, written as PNG.
pub struct LineChart<'a> {
    /// Title line.
    pub title: &'a str,
    /// X axis label (with its unit).
    pub x_label: &'a str,
    /// Y axis label (with its unit).
    pub y_label: &'a str,
    /// Y range.
    pub y_range: (f64, f64),
    /// Lines.
    pub series: &'a [Series],
    /// A dot at every point (off for dense curves).
    pub markers: bool,
}

/// Size of a line chart, px.
pub const LINE_CHART_SIZE: (u32, u32) = (900, 600);

impl LineChart<'_> {
    /// Draws the chart into `path` (PNG, 900 × 600 px).
    pub fn write_png(&self, path: &Path) -> Result<()> {
        write_png(self, LINE_CHART_SIZE, path)
    }
}

impl Drawing for LineChart<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let xs: Vec<f64> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .collect();
        let (mut x0, mut x1) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        if !x0.is_finite() {
            (x0, x1) = (0.0, 1.0);
        }
        let pad = ((x1 - x0) * 0.06).max(1e-3);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 24))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), self.y_range.0..self.y_range.1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .x_label_formatter(&|x: &f64| trim_number(*x))
            .y_label_formatter(&|y: &f64| trim_number(*y))
            .max_light_lines(1)
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        // Each series is nudged sideways a little so that intervals at one x stay apart.
        let n = self.series.len() as f64;
        for (k, s) in self.series.iter().enumerate() {
            let dx = (k as f64 - 0.5 * (n - 1.0)) * 0.006 * (x1 - x0 + 2.0 * pad);
            let points: Vec<(f64, f64, f64, f64)> = s
                .points
                .iter()
                .map(|&(x, y, lo, hi)| (x + dx, y, lo, hi))
                .collect();
            let colour = strategy_colour(&s.strategy);
            let style = ShapeStyle::from(&colour).stroke_width(2);
            let xy = points.iter().map(|p| (p.0, p.1));
            let drawn = if s.dashed {
                chart.draw_series(DashedLineSeries::new(xy, 8, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(xy, style))?
            };
            let dashed = s.dashed;
            drawn.label(s.label.as_str()).legend(move |(x, y)| {
                let style = colour.stroke_width(3);
                if dashed {
                    PathElement::new(vec![(x, y), (x + 7, y)], style)
                } else {
                    PathElement::new(vec![(x, y), (x + 20, y)], style)
                }
            });
            chart.draw_series(points.iter().filter(|p| p.3 > p.2).map(|&(x, y, lo, hi)| {
                ErrorBar::new_vertical(x, lo, y, hi, colour.stroke_width(1), 8)
            }))?;
            if self.markers {
                chart.draw_series(
                    points
                        .iter()
                        .map(|&(x, y, _, _)| Circle::new((x, y), 4, colour.filled())),
                )?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chart_is_a_png_with_the_series_colours_in_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.png");
        let series = vec![
            Series {
                label: "fbe".into(),
                strategy: "fbe".into(),
                dashed: false,
                points: vec![(0.0, 60.0, 50.0, 70.0), (0.1, 40.0, 30.0, 50.0)],
            },
            Series {
                label: "my_agent".into(),
                strategy: "my_agent".into(),
                dashed: true,
                points: vec![(0.0, 20.0, 10.0, 30.0), (0.1, 25.0, 15.0, 35.0)],
            },
        ];
        LineChart {
            title: "SR against detector.false_positives_per_frame",
            x_label: "false positives per frame",
            y_label: "SR (%)",
            y_range: (0.0, 100.0),
            series: &series,
            markers: true,
        }
        .write_png(&path)
        .unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (900, 600));
        for label in ["fbe", "my_agent"] {
            let c = strategy_colour(label);
            let n = img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
            assert!(n > 100, "{label}: {n} pixels of its colour");
        }
        // Text was drawn: dark pixels beyond the axes' lines.
        let dark = img.pixels().filter(|p| p.0.iter().all(|&v| v < 60)).count();
        assert!(dark > 2000, "{dark} dark pixels");
        assert_eq!(strategy_colour("my_agent"), strategy_colour("my_agent"));
    }
}
