//! Line plots as SVG, on plotters' SVG backend. No font is loaded: plotters' SVG backend
//! writes text as SVG `<text>`, which the browser sets in its own sans-serif, so the page needs
//! no font file and the build no system font library.

use crate::ReportError;
use plotters::prelude::*;

/// One series of a plot.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Its name in the legend (empty: no legend entry).
    pub name: String,
    /// `(x, y)`; non-finite points break the line.
    pub points: Vec<(f64, f64)>,
    /// A band about it, `(x, low, high)` (empty: none).
    pub band: Vec<(f64, f64, f64)>,
    /// Its colour.
    pub colour: [u8; 3],
    /// Dots instead of a line.
    pub dots: bool,
}

/// A vertical or horizontal mark with its label.
#[derive(Clone, Debug)]
pub struct Mark {
    /// Where, on its axis.
    pub at: f64,
    /// `true`: a vertical line at x = `at`; `false`: a horizontal one at y = `at`.
    pub vertical: bool,
    /// Its label (empty: none).
    pub label: String,
    /// Its colour.
    pub colour: [u8; 3],
}

/// A plot.
#[derive(Clone, Debug)]
pub struct Plot {
    /// Its title.
    pub title: String,
    /// The x axis's label.
    pub x_label: String,
    /// The y axis's label.
    pub y_label: String,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Marks drawn over them.
    pub marks: Vec<Mark>,
    /// Size in pixels.
    pub size: (u32, u32),
    /// The y range to show (`None`: from the data).
    pub y_range: Option<(f64, f64)>,
}

impl Plot {
    /// An empty plot of `size`.
    pub fn new(title: &str, x_label: &str, y_label: &str, size: (u32, u32)) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            marks: Vec::new(),
            size,
            y_range: None,
        }
    }
}

/// The range of `values` padded by 5% (a unit range about a single value; `(0, 1)` for none).
fn padded(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1e-12) {
        let d = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
        return (lo - d, hi + d);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// The plot as an SVG document.
pub fn svg(plot: &Plot) -> Result<String, ReportError> {
    let fail = |e: String| ReportError::Plot {
        title: plot.title.clone(),
        message: e,
    };
    let xs = plot
        .series
        .iter()
        .flat_map(|s| {
            s.points
                .iter()
                .map(|p| p.0)
                .chain(s.band.iter().map(|b| b.0))
        })
        .chain(plot.marks.iter().filter(|m| m.vertical).map(|m| m.at));
    let (x0, x1) = padded(xs);
    let (y0, y1) = plot.y_range.unwrap_or_else(|| {
        padded(
            plot.series
                .iter()
                .flat_map(|s| {
                    s.points
                        .iter()
                        .map(|p| p.1)
                        .chain(s.band.iter().flat_map(|b| [b.1, b.2]))
                })
                .chain(plot.marks.iter().filter(|m| !m.vertical).map(|m| m.at)),
        )
    });
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, plot.size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(&plot.title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(62)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| fail(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc(plot.x_label.as_str())
            .y_desc(plot.y_label.as_str())
            .x_labels(6)
            .y_labels(5)
            .light_line_style(RGBColor(238, 238, 238))
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(|e| fail(e.to_string()))?;
        for s in &plot.series {
            let c = rgb(s.colour);
            if s.band.len() >= 2 {
                let mut outline: Vec<(f64, f64)> = s.band.iter().map(|b| (b.0, b.2)).collect();
                outline.extend(s.band.iter().rev().map(|b| (b.0, b.1)));
                outline.retain(|p| p.0.is_finite() && p.1.is_finite());
                chart
                    .draw_series(std::iter::once(Polygon::new(outline, c.mix(0.18).filled())))
                    .map_err(|e| fail(e.to_string()))?;
            }
            let drawn = if s.dots {
                chart
                    .draw_series(
                        s.points
                            .iter()
                            .filter(|p| p.0.is_finite() && p.1.is_finite())
                            .map(|p| Circle::new(*p, 2, c.filled())),
                    )
                    .map_err(|e| fail(e.to_string()))?
            } else {
                let mut last = None;
                for run in runs(&s.points) {
                    last = Some(
                        chart
                            .draw_series(LineSeries::new(run, c.stroke_width(2)))
                            .map_err(|e| fail(e.to_string()))?,
                    );
                }
                match last {
                    Some(a) => a,
                    None => continue,
                }
            };
            if !s.name.is_empty() {
                drawn.label(s.name.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            }
        }
        for m in &plot.marks {
            let c = rgb(m.colour);
            let line = if m.vertical {
                vec![(m.at, y0), (m.at, y1)]
            } else {
                vec![(x0, m.at), (x1, m.at)]
            };
            let drawn = chart
                .draw_series(std::iter::once(PathElement::new(line, c.stroke_width(1))))
                .map_err(|e| fail(e.to_string()))?;
            if !m.label.is_empty() {
                drawn.label(m.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(1))
                });
            }
        }
        let named = plot.series.iter().any(|s| !s.name.is_empty())
            || plot.marks.iter().any(|m| !m.label.is_empty());
        if named {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(200, 200, 200))
                .label_font(("sans-serif", 11))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| fail(e.to_string()))?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    Ok(out)
}

/// The stretches of finite points (a non-finite point breaks the line).
fn runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            out.last_mut().expect("never empty").push(*p);
        } else if !out.last().expect("never empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_is_an_svg_with_its_text() {
        let mut p = Plot::new("offset <over> time", "t [s]", "offset [ms]", (400, 240));
        p.series.push(Series {
            name: "lidar_b".into(),
            points: vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 1.5), (3.0, 1.2)],
            band: vec![(0.0, 0.5, 1.5), (3.0, 0.7, 1.7)],
            colour: [31, 119, 180],
            dots: false,
        });
        p.marks.push(Mark {
            at: 1.5,
            vertical: true,
            label: "change".into(),
            colour: [200, 0, 0],
        });
        let s = svg(&p).unwrap();
        assert!(s.starts_with("<svg"));
        assert!(s.contains("lidar_b") && s.contains("change"));
        assert!(!s.contains("<over>"), "the title is escaped");
    }

    #[test]
    fn an_empty_plot_still_draws() {
        let p = Plot::new("nothing", "x", "y", (200, 120));
        assert!(svg(&p).unwrap().contains("nothing"));
    }

    #[test]
    fn ranges_are_padded_and_never_empty() {
        assert_eq!(padded([].into_iter()), (0.0, 1.0));
        let (lo, hi) = padded([2.0, 2.0].into_iter());
        assert!(lo < 2.0 && hi > 2.0);
        let (lo, hi) = padded([0.0, 10.0, f64::NAN].into_iter());
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
    }
}
