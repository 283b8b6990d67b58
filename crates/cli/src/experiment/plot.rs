//! Line charts as SVG and PNG, drawn by hand (the PNG with sonar-sim's rasteriser and bitmap font), so
//! nothing depends on system fonts or a plotting library.

use crate::draw::canvas::RgbImage;
use std::fmt::Write;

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

const W: f64 = 720.0;
const H: f64 = 440.0;
const L: f64 = 70.0;
const R: f64 = 190.0;
const T: f64 = 40.0;
const B: f64 = 55.0;

fn colour(i: usize) -> [u8; 3] {
    const C: [[u8; 3]; 8] = [
        [31, 119, 180],
        [214, 39, 40],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
    ];
    C[i % C.len()]
}

impl Chart {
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
    fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let (x0, x1) = self.x_range();
        let (y0, y1) = self.y_range;
        (L + (x - x0) / (x1 - x0) * (W - L - R), H - B - (y.clamp(y0, y1) - y0) / (y1 - y0) * (H - T - B))
    }
    fn ticks(lo: f64, hi: f64) -> Vec<f64> {
        let span = hi - lo;
        let raw = span / 6.0;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(mag * 10.0);
        let mut v = Vec::new();
        let mut t = (lo / step).ceil() * step;
        while t <= hi + 1e-9 {
            v.push(t);
            t += step;
        }
        v
    }
    fn fmt_tick(v: f64) -> String {
        if (v - v.round()).abs() < 1e-9 {
            format!("{}", v.round() as i64)
        } else {
            format!("{v:.2}")
        }
    }

    /// The chart as SVG text.
    pub fn svg(&self) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"#
        );
        let _ = write!(s, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = write!(
            s,
            r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            esc(&self.title)
        );
        let (x0, x1) = self.x_range();
        for t in Self::ticks(self.y_range.0, self.y_range.1) {
            let (_, y) = self.map(x0, t);
            let _ = write!(
                s,
                r##"<line x1="{L}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                W - R,
                L - 6.0,
                y + 4.0,
                Self::fmt_tick(t)
            );
        }
        for t in Self::ticks(x0, x1) {
            let (x, _) = self.map(t, self.y_range.0);
            let _ = write!(
                s,
                r##"<line x1="{x:.1}" y1="{T}" x2="{x:.1}" y2="{:.1}" stroke="#eee"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                H - B,
                H - B + 16.0,
                Self::fmt_tick(t)
            );
        }
        let _ = write!(
            s,
            r#"<rect x="{L}" y="{T}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            W - L - R,
            H - T - B
        );
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (L + W - R) / 2.0,
            H - 12.0,
            esc(&self.x_label)
        );
        let _ = write!(
            s,
            r#"<text transform="translate(18 {}) rotate(-90)" text-anchor="middle">{}</text>"#,
            (T + H - B) / 2.0,
            esc(&self.y_label)
        );
        for (i, se) in self.series.iter().enumerate() {
            let [r, g, b] = colour(i);
            if let Some(band) = &se.band {
                let mut d = String::new();
                for (k, (p, (lo, _))) in se.points.iter().zip(band).enumerate() {
                    let (x, y) = self.map(p.0, *lo);
                    let _ = write!(d, "{}{x:.1},{y:.1} ", if k == 0 { "M" } else { "L" });
                }
                for (p, (_, hi)) in se.points.iter().zip(band).rev() {
                    let (x, y) = self.map(p.0, *hi);
                    let _ = write!(d, "L{x:.1},{y:.1} ");
                }
                let _ = write!(
                    s,
                    r#"<path d="{d}Z" fill="rgb({r},{g},{b})" fill-opacity="0.15" stroke="none"/>"#
                );
            }
            let pts: Vec<String> = se
                .points
                .iter()
                .map(|p| {
                    let (x, y) = self.map(p.0, p.1);
                    format!("{x:.1},{y:.1}")
                })
                .collect();
            let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
            let _ = write!(
                s,
                r#"<polyline points="{}" fill="none" stroke="rgb({r},{g},{b})" stroke-width="2"{dash}/>"#,
                pts.join(" ")
            );
            let ly = T + 14.0 + i as f64 * 18.0;
            let _ = write!(
                s,
                r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="rgb({r},{g},{b})" stroke-width="3"{dash}/><text x="{:.1}" y="{:.1}">{}</text>"#,
                W - R + 12.0,
                W - R + 34.0,
                W - R + 40.0,
                ly + 4.0,
                esc(&se.name)
            );
        }
        s.push_str("</svg>\n");
        s
    }

    /// The chart as a PNG image.
    pub fn png(&self) -> RgbImage {
        let mut img = RgbImage::new(W as u32, H as u32, [255, 255, 255]);
        let black = [0, 0, 0];
        let (x0, x1) = self.x_range();
        let tw = |t: &str| RgbImage::text_width(t, 1) as f64;
        for t in Self::ticks(self.y_range.0, self.y_range.1) {
            let (_, y) = self.map(x0, t);
            img.line((L, y), (W - R, y), 1.0, [221, 221, 221]);
            let label = Self::fmt_tick(t);
            img.text((L - 6.0 - tw(&label)) as i64, (y - 3.0) as i64, &label, 1, black);
        }
        for t in Self::ticks(x0, x1) {
            let (x, _) = self.map(t, self.y_range.0);
            img.line((x, T), (x, H - B), 1.0, [238, 238, 238]);
            let label = Self::fmt_tick(t);
            img.text((x - tw(&label) / 2.0) as i64, (H - B + 8.0) as i64, &label, 1, black);
        }
        for (i, se) in self.series.iter().enumerate() {
            let c = colour(i);
            if let Some(band) = &se.band {
                let light = [
                    (c[0] as u16 * 3 / 10 + 178) as u8,
                    (c[1] as u16 * 3 / 10 + 178) as u8,
                    (c[2] as u16 * 3 / 10 + 178) as u8,
                ];
                for (p, (lo, hi)) in se.points.iter().zip(band) {
                    img.line(self.map(p.0, *lo), self.map(p.0, *hi), 3.0, light);
                }
            }
            for w in se.points.windows(2) {
                let (a, b) = (self.map(w[0].0, w[0].1), self.map(w[1].0, w[1].1));
                if se.dashed {
                    dashed(&mut img, a, b, c);
                } else {
                    img.line(a, b, 2.0, c);
                }
            }
            let ly = T + 14.0 + i as f64 * 18.0;
            img.line((W - R + 12.0, ly), (W - R + 34.0, ly), 3.0, c);
            img.text((W - R + 40.0) as i64, (ly - 3.0) as i64, &se.name, 1, black);
        }
        for (a, b) in [
            ((L, T), (W - R, T)),
            ((W - R, T), (W - R, H - B)),
            ((W - R, H - B), (L, H - B)),
            ((L, H - B), (L, T)),
        ] {
            img.line(a, b, 1.0, black);
        }
        let title_w = RgbImage::text_width(&self.title, 2) as f64;
        img.text((((L + W - R) - title_w) / 2.0).max(2.0) as i64, 12, &self.title, 2, black);
        img.text(
            ((L + W - R) / 2.0 - tw(&self.x_label) / 2.0) as i64,
            (H - 22.0) as i64,
            &self.x_label,
            1,
            black,
        );
        img.text(4, (T - 14.0) as i64, &self.y_label, 1, black);
        img
    }
}

/// A dashed line: 6 px drawn, 4 px left out.
fn dashed(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let mut s = 0.0;
    while s < len {
        let e = (s + 6.0).min(len);
        let p = |t: f64| (a.0 + (b.0 - a.0) * t / len, a.1 + (b.1 - a.1) * t / len);
        img.line(p(s), p(e), 2.0, c);
        s += 10.0;
    }
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
