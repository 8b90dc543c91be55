//! Line plots as PNG, for what people would rather look at than read: the error of each
//! joint against frames, a servo error against time. Labels use DejaVu Sans from Debian's
//! fonts-dejavu-core (installed by scripts/install-deps.sh).

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, bail};
use plotters::prelude::*;

const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// One line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// A point drawn as a dot in the series' colour, not joined to the line (a final
    /// result that no step of the line reached).
    pub dot: Option<(f64, f64)>,
}

/// Registers the label font once; a missing font is an error that says what to install.
fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT)
                .map_err(|e| format!("cannot read the plot font {FONT} ({e}); apt-get install fonts-dejavu-core"))?;
            plotters::style::register_font("sans-serif", FontStyle::Normal, Box::leak(bytes.into_boxed_slice()))
                .map_err(|_| format!("{FONT} is not a font plotters can read"))
        })
        .clone()
        .map_err(anyhow::Error::msg)
}

/// Writes a 900×540 PNG line plot of `series` (non-finite points are left out).
pub fn line_plot(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series]) -> Result<()> {
    register_font()?;
    let finite = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite();
    let points: Vec<(f64, f64)> =
        series.iter().flat_map(|s| s.points.iter().chain(&s.dot).copied().filter(finite)).collect();
    if points.is_empty() {
        bail!("{}: nothing to plot", path.display());
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in &points {
        (x0, x1, y0, y1) = (x0.min(*x), x1.max(*x), y0.min(*y), y1.max(*y));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if series.iter().any(|s| s.dot.is_some()) {
        // Room for the dots at the right end.
        x1 += (x1 - x0) * 0.02;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 14)).draw()?;
        for (i, s) in series.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(s.points.iter().copied().filter(finite), colour.stroke_width(2)))?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
            chart.draw_series(s.dot.filter(finite).map(|p| Circle::new(p, 5, colour.filled())))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("cannot write the plot {}", path.display()))
}

/// Viridis, from dark purple (0) to yellow (1), by linear interpolation of five stops.
fn viridis(v: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] =
        [(68.0, 1.0, 84.0), (59.0, 82.0, 139.0), (33.0, 145.0, 140.0), (94.0, 201.0, 98.0), (253.0, 231.0, 37.0)];
    let t = if v.is_finite() { v.clamp(0.0, 1.0) * 4.0 } else { 0.0 };
    let k = (t.floor() as usize).min(3);
    let f = t - k as f64;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f) as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A 960×600 PNG (its bytes) of `value(x, y)` in [0, 1] over the box `x` × `y` with a
/// viridis colour bar, and `points` on it: filled black dots where `true`, hollow white rings
/// where `false`. Non-finite values are drawn grey.
pub fn heat_map(
    title: &str,
    (x_label, [x0, x1]): (&str, [f64; 2]),
    (y_label, [y0, y1]): (&str, [f64; 2]),
    value_label: &str,
    value: impl Fn(f64, f64) -> f64,
    points: &[(f64, f64, bool)],
) -> Result<Vec<u8>> {
    register_font()?;
    if !(x1 > x0 && y1 > y0) {
        bail!("the box {x0}..{x1} × {y0}..{y1} of the picture is empty");
    }
    let (columns, rows) = (160, 100);
    let (width, height) = (960u32, 600u32);
    let mut rgb = vec![0u8; (width * height * 3) as usize];
    let mut draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        let (main, bar) = root.split_horizontally(840);
        let mut chart = ChartBuilder::on(&main)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart.configure_mesh().disable_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 14)).draw()?;
        let (dx, dy) = ((x1 - x0) / columns as f64, (y1 - y0) / rows as f64);
        chart.draw_series((0..columns).flat_map(|i| (0..rows).map(move |j| (i, j))).map(|(i, j)| {
            let (x, y) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
            let v = value(x + dx / 2.0, y + dy / 2.0);
            let colour = if v.is_finite() { viridis(v) } else { RGBColor(128, 128, 128) };
            Rectangle::new([(x, y), (x + dx, y + dy)], colour.filled())
        }))?;
        chart.draw_series(
            points.iter().filter(|p| !p.2).map(|&(x, y, _)| Circle::new((x, y), 3, WHITE.stroke_width(1))),
        )?;
        chart.draw_series(points.iter().filter(|p| p.2).map(|&(x, y, _)| Circle::new((x, y), 3, BLACK.filled())))?;
        let mut scale = ChartBuilder::on(&bar)
            .margin_top(44)
            .margin_bottom(52)
            .margin_right(50)
            .y_label_area_size(0)
            .right_y_label_area_size(36)
            .caption(value_label, ("sans-serif", 16))
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        scale.configure_mesh().disable_mesh().disable_x_axis().label_style(("sans-serif", 13)).draw()?;
        scale.draw_series((0..100).map(|k| {
            let v = k as f64 / 100.0;
            Rectangle::new([(0.0, v), (1.0, v + 0.01)], viridis(v + 0.005).filled())
        }))?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow::anyhow!("cannot draw the picture: {e}"))?;
    crate::png_out::encode(width, height, png::ColorType::Rgb, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_is_a_png_of_the_requested_size() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("plot.png");
        let series = vec![
            Series { name: "a".into(), points: (0..20).map(|i| (i as f64, (i as f64).sqrt())).collect(), dot: None },
            Series { name: "b".into(), points: vec![(0.0, 1.0), (5.0, f64::NAN), (19.0, 0.5)], dot: Some((21.0, 0.1)) },
        ];
        line_plot(&path, "test", "frame", "error [°]", &series).expect("plot");
        let image = crate::recording::read_png(&path).expect("a PNG");
        assert_eq!((image.width, image.height), (900, 540));
        assert!(line_plot(&path, "t", "x", "y", &[]).is_err(), "nothing to plot is an error");
    }

    #[test]
    fn a_heat_map_shows_the_values_in_viridis_with_its_points() {
        let points = [(0.5, 0.5, true), (0.2, 0.8, false)];
        let png = heat_map("test", ("x", [0.0, 1.0]), ("y", [0.0, 1.0]), "R", |x, _| x, &points).expect("heat map");
        let image = crate::recording::decode_png(std::io::Cursor::new(png), "the heat map").expect("a PNG");
        assert_eq!((image.width, image.height), (960, 600));
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert!(heat_map("t", ("x", [1.0, 1.0]), ("y", [0.0, 1.0]), "R", |_, _| 0.0, &[]).is_err());
    }
}
