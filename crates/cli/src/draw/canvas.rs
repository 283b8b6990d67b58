//! A small RGB canvas (blended pixels, filled discs, thick lines, text in the embedded font) and its PNG
//! encoding, for the plan and grid pictures.

use anyhow::{Context, Result};

/// An RGB image, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Row-major RGB bytes.
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// A `width` x `height` image filled with `rgb`.
    pub fn new(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let mut pixels = Vec::with_capacity(width as usize * height as usize * 3);
        for _ in 0..width as usize * height as usize {
            pixels.extend_from_slice(&rgb);
        }
        Self { width, height, pixels }
    }
    /// Blends `rgb` into pixel (x, y) with opacity `alpha` (0..1); outside pixels are ignored.
    pub fn blend(&mut self, x: i64, y: i64, rgb: [u8; 3], alpha: f64) {
        if x < 0 || y < 0 || x >= i64::from(self.width) || y >= i64::from(self.height) {
            return;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        for (px, &c) in self.pixels[i..i + 3].iter_mut().zip(&rgb) {
            let old = f64::from(*px);
            *px = (old + (f64::from(c) - old) * alpha).round() as u8;
        }
    }
    /// Encodes as PNG.
    pub fn to_png(&self) -> Result<Vec<u8>> {
        encode_png(self.width, self.height, &self.pixels)
    }
    /// A line from `a` to `b` (pixel coordinates), `width_px` wide.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), width_px: f64, rgb: [u8; 3]) {
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let steps = (len.ceil() as usize).max(1);
        // At least 0.75 px, so that a one-pixel line on whole coordinates still covers pixel centres.
        let r = (width_px * 0.5).max(0.75);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            self.disc(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, r, rgb);
        }
    }

    /// A filled disc of radius `r` pixels at (cx, cy).
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, rgb: [u8; 3]) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (x, y) = (cx.floor() as i64 + dx, cy.floor() as i64 + dy);
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                if d <= r {
                    self.blend(x, y, rgb, 1.0);
                }
            }
        }
    }

    /// Draws `text` in the embedded font, `size_px` high, centred on (x, y).
    pub fn text_centred(&mut self, x: f64, y: f64, text: &str, size_px: f64, rgb: [u8; 3]) -> Result<()> {
        use plotters::prelude::*;
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        super::font::ensure_registered()?;
        let colour = RGBColor(rgb[0], rgb[1], rgb[2]);
        let style = TextStyle::from((super::font::FAMILY, size_px).into_font())
            .color(&colour)
            .pos(Pos::new(HPos::Center, VPos::Center));
        let root =
            BitMapBackend::with_buffer(&mut self.pixels, (self.width, self.height)).into_drawing_area();
        root.draw(&Text::new(text, (x.round() as i32, y.round() as i32), style))
            .map_err(|e| anyhow::anyhow!("drawing text: {e}"))?;
        root.present().map_err(|e| anyhow::anyhow!("drawing text: {e}"))?;
        Ok(())
    }
}

/// Encodes row-major RGB bytes, row 0 at the top, as PNG.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .context("encoding PNG")?;
    Ok(out)
}
