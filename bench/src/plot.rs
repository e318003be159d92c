//! SVG charts for `cargo xtask bench`, drawn with `plotters` (SVG backend
//! only: no fonts or image codecs in the build).

use plotters::prelude::*;
use std::path::Path;

/// One named series of (x, y) points.
pub struct Series {
    /// Legend label.
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// Axis scaling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// Linear.
    Linear,
    /// Base-10 logarithmic (values ≤ 0 are clamped to the smallest
    /// positive one).
    Log,
}

/// Why a chart could not be written.
#[derive(Debug)]
pub struct PlotError(pub String);

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "plot: {}", self.0)
    }
}
impl std::error::Error for PlotError {}

fn range(values: impl Iterator<Item = f64>, scale: Scale) -> (f64, f64) {
    let v: Vec<f64> = values
        .filter(|x| x.is_finite() && (scale == Scale::Linear || *x > 0.0))
        .collect();
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        return if scale == Scale::Log {
            (0.1, 10.0)
        } else {
            (0.0, 1.0)
        };
    }
    match scale {
        Scale::Log => (lo / 2.0, hi * 2.0),
        Scale::Linear => {
            let pad = ((hi - lo) * 0.08).max(1e-9);
            ((lo - pad).min(0.0), hi + pad)
        }
    }
}

/// Writes a scatter chart with lines through each series' points (sorted
/// by x) to `path` as SVG.
pub fn chart(
    path: &Path,
    title: &str,
    (x_label, x_scale): (&str, Scale),
    (y_label, y_scale): (&str, Scale),
    series: &[Series],
) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError(e.to_string());
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (x0, x1) = range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.0)),
        x_scale,
    );
    let (y0, y1) = range(
        series.iter().flat_map(|s| s.points.iter().map(|p| p.1)),
        y_scale,
    );
    let clamp = |v: f64, lo: f64, s: Scale| if s == Scale::Log { v.max(lo) } else { v };
    let mut builder = ChartBuilder::on(&root);
    builder
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .draw()
                .map_err(|e| err(&e))?;
            for (k, s) in series.iter().enumerate() {
                let color = Palette99::pick(k).to_rgba();
                let mut pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .map(|&(x, y)| (clamp(x, x0, x_scale), clamp(y, y0, y_scale)))
                    .collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(|e| err(&e))?
                    .label(s.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                    .map_err(|e| err(&e))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }};
    }
    match (x_scale, y_scale) {
        (Scale::Log, Scale::Log) => draw!(builder
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| err(&e))?),
        (Scale::Log, Scale::Linear) => draw!(builder
            .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
            .map_err(|e| err(&e))?),
        (Scale::Linear, Scale::Log) => draw!(builder
            .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
            .map_err(|e| err(&e))?),
        (Scale::Linear, Scale::Linear) => draw!(builder
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?),
    }
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_an_svg_with_every_series() {
        let p = std::env::temp_dir().join(format!("bench-plot-{}.svg", std::process::id()));
        let s = [
            Series {
                name: "cpu-single f32".into(),
                points: vec![(100.0, 0.001), (200.0, 0.0)],
            },
            Series {
                name: "cpu-bvh f64".into(),
                points: vec![(5000.0, 0.0)],
            },
        ];
        chart(
            &p,
            "frame time vs wrong pixels",
            ("frame ms", Scale::Log),
            ("wrong %", Scale::Linear),
            &s,
        )
        .unwrap();
        let svg = std::fs::read_to_string(&p).unwrap();
        assert!(svg.starts_with("<svg") || svg.contains("<svg"));
        assert!(svg.contains("cpu-single f32") && svg.contains("cpu-bvh f64"));
    }
}
