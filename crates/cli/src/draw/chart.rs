//! Line charts as SVG and PNG through plotters, with DejaVu Sans embedded in the binary (no system
//! fonts). The legend sits in its own column beside the plot, so it never hides data; confidence bands
//! are shaded; reference values (the paper's) are dashed.

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One curve: points, and optionally a band (low, high) at the same x.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub band: Option<Vec<(f64, f64)>>,
    /// Drawn dashed (a reference, such as the paper's value).
    pub dashed: bool,
}

/// A chart.
#[derive(Debug, Clone)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub y_range: (f64, f64),
    pub series: Vec<Series>,
}

/// Image size, pixels.
const SIZE: (u32, u32) = (800, 460);
/// Width of the legend column, pixels.
const LEGEND_W: u32 = 210;
/// The font family of every text.
const FONT: &str = crate::draw::font::FAMILY;

/// The colour of series `i` (matplotlib's tab10, which prints and projects well).
fn colour(i: usize) -> RGBColor {
    const C: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (214, 39, 40),
        (44, 160, 44),
        (255, 127, 14),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = C[i % C.len()];
    RGBColor(r, g, b)
}

fn draw_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow!("drawing a chart: {e}")
}

/// A tick's label: with `decimals` (every tick of a fraction axis alike), else whole numbers as such and
/// the rest with one decimal.
fn tick_label(v: f64, decimals: Option<usize>) -> String {
    match decimals {
        Some(d) => format!("{v:.d$}"),
        None if (v - v.round()).abs() < 1e-9 => format!("{}", v.round()),
        None => format!("{v:.1}"),
    }
}

/// Whether every x of the chart is a whole number (counts).
fn whole_x_data(c: &Chart) -> bool {
    c.series.iter().all(|s| s.points.iter().all(|p| (p.0 - p.0.round()).abs() < 1e-9))
}

impl Chart {
    /// The earlier series whose points are exactly these (it would be drawn over and hidden), if any.
    fn same_as(&self, i: usize) -> Option<usize> {
        let p = &self.series[i].points;
        (0..i).find(|&j| !p.is_empty() && self.series[j].points == *p)
    }

    /// The x range of the data (a unit range around a single value).
    fn x_range(&self) -> (f64, f64) {
        let xs = self.series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let (lo, hi) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
        if lo > hi {
            (0.0, 1.0)
        } else if lo == hi {
            (lo - 1.0, hi + 1.0)
        } else {
            (lo, hi)
        }
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(draw_err)?;
        let (plot, legend) = root.split_horizontally(SIZE.0 - LEGEND_W);
        let (x0, x1) = self.x_range();
        let (y0, y1) = self.y_range;
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, (FONT, 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(58)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        // Fractions (accuracies, probabilities) all with two decimals, "0.00" to "1.00", not "0", "0.90", "1".
        let fraction_y = y1 - y0 <= 1.5;
        // Whole-numbered x (counts) over a short range: one label per whole number, no halves.
        let whole_x = whole_x_data(self);
        let fraction_x = !whole_x && x1 - x0 <= 1.5;
        let x_labels = if whole_x && x1 - x0 <= 20.0 { (x1 - x0).round() as usize + 1 } else { 10 };
        chart
            .configure_mesh()
            .x_labels(x_labels)
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .axis_desc_style((FONT, 15))
            .label_style((FONT, 13))
            .light_line_style(WHITE)
            .bold_line_style(RGBColor(225, 225, 225))
            .x_label_formatter(&|v| tick_label(*v, fraction_x.then_some(1)))
            .y_label_formatter(&|v| tick_label(*v, fraction_y.then_some(2)))
            .draw()
            .map_err(draw_err)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = colour(i);
            if let Some(band) = &s.band {
                // Within the plot: an interval reaching past 1.0 is drawn to the top, not over the title.
                let within = |v: f64| v.clamp(y0, y1);
                let mut outline: Vec<(f64, f64)> =
                    s.points.iter().zip(band).map(|(p, b)| (p.0, within(b.1))).collect();
                outline.extend(s.points.iter().zip(band).rev().map(|(p, b)| (p.0, within(b.0))));
                chart.draw_series([Polygon::new(outline, c.mix(0.18).filled())]).map_err(draw_err)?;
            }
            let clamped: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (x, y.clamp(y0, y1))).collect();
            // A series drawn exactly over an earlier one is dashed, so that both colours show.
            if s.dashed || self.same_as(i).is_some() {
                chart
                    .draw_series(DashedLineSeries::new(clamped.clone(), 7, 5, c.stroke_width(2)))
                    .map_err(draw_err)?;
            } else {
                chart.draw_series(LineSeries::new(clamped.clone(), c.stroke_width(2))).map_err(draw_err)?;
            }
            // A series of one point draws no line: a marker shows it (and what its legend entry means).
            if clamped.len() == 1 {
                chart
                    .draw_series(clamped.iter().map(|&p| Circle::new(p, 4, c.filled())))
                    .map_err(draw_err)?;
            }
        }
        self.draw_legend(&legend)
    }

    /// The legend: one row a series (a line sample, dashed for references, and the name), in the column
    /// right of the plot.
    fn draw_legend<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> Result<()> {
        let style = TextStyle::from((FONT, 13).into_font()).color(&BLACK);
        let small = TextStyle::from((FONT, 11).into_font()).color(&RGBColor(90, 90, 90));
        let mut y = 52 - 20;
        for (i, s) in self.series.iter().enumerate() {
            y += 20;
            let c = colour(i);
            if s.dashed || self.same_as(i).is_some() {
                for k in 0..3 {
                    let x = 4 + 10 * k;
                    area.draw(&PathElement::new(vec![(x, y), (x + 6, y)], c.stroke_width(2)))
                        .map_err(draw_err)?;
                }
            } else {
                if s.band.is_some() {
                    area.draw(&Rectangle::new([(4, y - 6), (30, y + 6)], c.mix(0.18).filled()))
                        .map_err(draw_err)?;
                }
                area.draw(&PathElement::new(vec![(4, y), (30, y)], c.stroke_width(2))).map_err(draw_err)?;
            }
            area.draw(&Text::new(s.name.clone(), (38, y - 7), style.clone())).map_err(draw_err)?;
            // A series hidden under an earlier one says so, on a line of its own.
            if let Some(j) = self.same_as(i) {
                y += 14;
                let note = format!("same as {}", self.series[j].name);
                area.draw(&Text::new(note, (38, y - 6), small.clone())).map_err(draw_err)?;
            }
        }
        if self.series.iter().any(|s| s.band.is_some()) {
            let y = y + 26;
            area.draw(&Text::new("shaded: 95% interval", (4, y), style.clone())).map_err(draw_err)?;
        }
        Ok(())
    }

    /// The chart as SVG text.
    pub fn svg(&self) -> Result<String> {
        crate::draw::font::ensure_registered()?;
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, SIZE).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(draw_err)?;
        }
        Ok(out)
    }

    /// The chart as PNG bytes.
    pub fn png(&self) -> Result<Vec<u8>> {
        crate::draw::font::ensure_registered()?;
        let mut rgb = vec![0u8; SIZE.0 as usize * SIZE.1 as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(draw_err)?;
        }
        crate::draw::canvas::encode_png(SIZE.0, SIZE.1, &rgb).context("encoding a chart")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            title: "Learning curve".into(),
            x_label: "training grids stored".into(),
            y_label: "accuracy".into(),
            y_range: (0.0, 1.0),
            series: vec![
                Series {
                    name: "grid set 0".into(),
                    points: vec![(1.0, 0.2), (10.0, 0.6), (33.0, 0.8)],
                    band: Some(vec![(0.1, 0.3), (0.5, 0.7), (0.75, 0.85)]),
                    dashed: false,
                },
                Series {
                    name: "paper: 87% at 33".into(),
                    points: vec![(1.0, 0.87), (33.0, 0.87)],
                    band: None,
                    dashed: true,
                },
            ],
        }
    }

    #[test]
    fn svg_has_real_text_and_every_series() {
        let svg = chart().svg().unwrap_or_else(|e| panic!("{e}"));
        for text in ["Learning curve", "training grids stored", "accuracy", "grid set 0", "paper: 87% at 33"]
        {
            assert!(svg.contains(text), "{text} missing");
        }
        assert!(svg.contains("stroke-dasharray") || svg.matches("<polyline").count() >= 3);
    }

    #[test]
    fn nothing_in_the_legend_is_hidden_in_the_plot() {
        let mut c = chart();
        let first = c.series[0].points.clone();
        c.series.push(Series { name: "a copy".into(), points: first, band: None, dashed: false });
        c.series.push(Series {
            name: "one point".into(),
            points: vec![(5.0, 0.5)],
            band: None,
            dashed: false,
        });
        // A band past the top of the range is drawn to the top.
        c.series[0].band = Some(vec![(0.1, 1.4), (0.5, 0.7), (0.75, 0.85)]);
        let svg = c.svg().unwrap_or_else(|e| panic!("{e}"));
        assert!(svg.contains("same as grid set 0"), "a series drawn over another says so");
        assert!(svg.contains("<circle"), "a one-point series shows as a marker");
        assert!(svg.contains("0.00") && svg.contains("1.00") && !svg.contains(">1<"), "ticks alike");
    }

    #[test]
    fn png_decodes_at_its_size_with_ink_in_the_legend_column() {
        let png = chart().png().unwrap_or_else(|e| panic!("{e}"));
        let img = image::load_from_memory(&png).unwrap_or_else(|e| panic!("{e}")).to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        // The legend column holds the series' colours; the plot holds the first series' line.
        let blue =
            |x0: u32, x1: u32| (x0..x1).any(|x| (0..SIZE.1).any(|y| img.get_pixel(x, y).0 == [31, 119, 180]));
        assert!(blue(SIZE.0 - LEGEND_W, SIZE.0), "legend sample");
        assert!(blue(80, SIZE.0 - LEGEND_W), "plotted line");
    }
}
