//! ROC curves like the paper's Figures 8–9: true positive rate against a
//! log-scaled false positive rate, one curve per transformation, drawn with
//! plotters to PNG and SVG.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

use crate::RocPoint;

/// Font files tried, in order, when none is given (Debian's fonts-dejavu-core
/// and fonts-liberation, and their usual places elsewhere).
pub const FONT_CANDIDATES: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
];

static FONT: OnceLock<Result<(), String>> = OnceLock::new();

/// Registers the font text is drawn with (once per process): `path`, or the
/// first of [`FONT_CANDIDATES`] that exists.
pub fn use_font(path: Option<&Path>) -> Result<(), String> {
    FONT.get_or_init(|| {
        let path = match path {
            Some(p) => p.to_path_buf(),
            None => FONT_CANDIDATES
                .iter()
                .map(Path::new)
                .find(|p| p.exists())
                .map(Path::to_path_buf)
                .ok_or_else(|| {
                    "no TrueType font found for the plots' text: install fonts-dejavu-core, or give one with --font"
                        .to_string()
                })?,
        };
        let bytes = std::fs::read(&path).map_err(|e| format!("font {}: {e}", path.display()))?;
        // plotters keeps fonts for the whole process.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{} is not a usable TrueType font", path.display()))
    })
    .clone()
}

/// One curve: a label and its ROC points.
pub struct Curve<'a> {
    pub label: &'a str,
    pub points: &'a [RocPoint],
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(0, 0, 0),
];

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    curves: &[Curve<'_>],
    min_fpr: f64,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(52)
        .build_cartesian_2d((min_fpr..1.0).log_scale(), 0.0..1.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("false positive rate")
        .y_desc("true positive rate")
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, c) in curves.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        // The operating points as a staircase; FPR below the axis is pinned
        // to its left end.
        let pts: Vec<(f64, f64)> = c
            .points
            .iter()
            .map(|p| (p.fpr.max(min_fpr), 1.0 - p.fnr))
            .collect();
        let width = if c.label == "All" { 3 } else { 2 };
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(width)))
            .map_err(err)?
            .label(c.label.to_string())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(width))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws `curves` to `png` and `svg` (either may be `None`). `min_fpr`: the
/// left end of the log axis (e.g. 1e-4).
pub fn roc_chart(
    title: &str,
    curves: &[Curve<'_>],
    min_fpr: f64,
    png: Option<&Path>,
    svg: Option<&Path>,
) -> Result<(), String> {
    use_font(None)?;
    let size = (720, 540);
    if let Some(p) = png {
        draw(
            BitMapBackend::new(p, size).into_drawing_area(),
            title,
            curves,
            min_fpr,
        )?;
    }
    if let Some(p) = svg {
        draw(
            SVGBackend::new(p, size).into_drawing_area(),
            title,
            curves,
            min_fpr,
        )?;
    }
    Ok(())
}
