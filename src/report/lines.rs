//! Line plots of several series on common axes (precision-premium curves, comparisons).

use std::path::Path;

use plotters::prelude::*;

/// One named series of (x, y) points.
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// 1-sigma errors of the points' y, drawn as bars where finite; empty: none.
    pub errors: Vec<f64>,
    /// A line without markers (a fitted curve), drawn thinner.
    pub line_only: bool,
}

/// Titles of a plot.
#[derive(Debug, Clone)]
pub struct Labels<'a> {
    pub title: &'a str,
    pub x: &'a str,
    pub y: &'a str,
}

fn bounds(series: &[Series]) -> (f64, f64, f64, f64) {
    let pts = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    for s in series {
        for (p, e) in s.points.iter().zip(&s.errors) {
            if p.1.is_finite() && e.is_finite() {
                y1 = y1.max(p.1 + e);
            }
        }
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| if b > a { 0.05 * (b - a) } else { 0.5 };
    // The y axis starts at zero (below it only for negative values), so that a flat curve looks
    // flat: a zoomed axis made the demo's +-0.3 mas bin noise look like structure.
    let y0 = y0.min(0.0);
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    (
        x0 - px,
        x1 + px,
        if y0 < 0.0 { y0 - py } else { 0.0 },
        y1 + py,
    )
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    series: &[Series],
    labels: &Labels,
) -> Result<(), super::Error>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| super::Error::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(e)?;
    let (x0, x1, y0, y1) = bounds(series);
    let mut chart = ChartBuilder::on(&root)
        .caption(labels.title, (super::font::FAMILY, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(labels.x)
        .y_desc(labels.y)
        .label_style((super::font::FAMILY, 14))
        .draw()
        .map_err(e)?;
    // A fitted curve takes the colour of the data series before it.
    let mut k = 0;
    for s in series {
        if !s.line_only {
            k += 1;
        }
        let color = Palette99::pick(k.max(1) - 1).to_rgba();
        let width = if s.line_only { 1 } else { 2 };
        let drawn = chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(width),
            ))
            .map_err(e)?;
        // A series without a label (the second edge of a band) has no legend entry.
        if !s.label.is_empty() {
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(width))
            });
        }
        if s.line_only {
            continue;
        }
        chart
            .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(e)?;
        chart
            .draw_series(
                s.points
                    .iter()
                    .zip(&s.errors)
                    .filter(|(p, err)| p.1.is_finite() && err.is_finite())
                    .map(|(&(x, y), &err)| {
                        ErrorBar::new_vertical(x, y - err, y, y + err, color.stroke_width(1), 6)
                    }),
            )
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((super::font::FAMILY, 14))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// Writes the plot as PNG (800 x 560) and SVG at `stem`.png / `stem`.svg.
pub fn write(stem: &Path, series: &[Series], labels: &Labels) -> Result<(), super::Error> {
    super::font::ensure_registered();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    draw(
        BitMapBackend::new(&png, (800, 560)).into_drawing_area(),
        &png,
        series,
        labels,
    )?;
    draw(
        SVGBackend::new(&svg, (800, 560)).into_drawing_area(),
        &svg,
        series,
        labels,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_with_text() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("curve");
        let s = vec![Series {
            label: "gauss".into(),
            points: vec![(5.0, 7.0), (15.0, 8.0), (25.0, 9.5)],
            errors: vec![0.5, f64::NAN, 0.4],
            line_only: false,
        }];
        write(
            &stem,
            &s,
            &Labels {
                title: "premium",
                x: "separation (arcsec)",
                y: "std (mas)",
            },
        )
        .unwrap();
        let png = std::fs::metadata(stem.with_extension("png")).unwrap().len();
        let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
        assert!(png > 1000, "png of {png} bytes");
        assert!(svg.contains("separation (arcsec)"));
    }
}
