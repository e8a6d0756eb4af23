//! One picture of an env's state: RGB8 pixels, row-major, and the few
//! drawing operations the built-in testbeds need (filled rectangles, discs,
//! thick lines). A raster crate would bring fonts and codecs this does not
//! use; these three shapes are all the 2-D pictures draw.

/// An RGB colour.
pub type Rgb = [u8; 3];

/// An image of `width × height` RGB8 pixels, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Frame {
    /// A frame filled with `background`.
    pub fn new(width: usize, height: usize, background: Rgb) -> Frame {
        let rgb = background.repeat(width * height);
        Frame { width, height, rgb }
    }

    /// The colour at `(x, y)`.
    pub fn pixel(&self, x: usize, y: usize) -> Rgb {
        let i = 3 * (y * self.width + x);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if (0..self.width as i64).contains(&x) && (0..self.height as i64).contains(&y) {
            let i = 3 * (y as usize * self.width + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Fills the rectangle from `(x, y)` of `w × h` pixels (clipped).
    pub fn rect(&mut self, x: f64, y: f64, w: f64, h: f64, c: Rgb) {
        let (x0, y0) = (x.round() as i64, y.round() as i64);
        let (x1, y1) = ((x + w).round() as i64, (y + h).round() as i64);
        for py in y0..y1 {
            for px in x0..x1 {
                self.put(px, py, c);
            }
        }
    }

    /// Fills the disc of radius `r` around `(cx, cy)`.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for py in y0..=y1 {
            for px in x0..=x1 {
                let (dx, dy) = (px as f64 + 0.5 - cx, py as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(px, py, c);
                }
            }
        }
    }

    /// A line from `a` to `b`, `width` pixels thick (discs along it).
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            self.disc(x, y, width / 2.0, c);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_land_where_asked_and_are_clipped() {
        let mut f = Frame::new(10, 8, [0, 0, 0]);
        f.rect(2.0, 1.0, 3.0, 2.0, [255, 0, 0]);
        assert_eq!(f.pixel(2, 1), [255, 0, 0]);
        assert_eq!(f.pixel(4, 2), [255, 0, 0]);
        assert_eq!(f.pixel(5, 2), [0, 0, 0]);
        assert_eq!(f.pixel(4, 3), [0, 0, 0]);
        f.disc(9.0, 7.0, 3.0, [0, 255, 0]);
        assert_eq!(f.pixel(9, 7), [0, 255, 0]);
        f.line((0.0, 7.0), (9.0, 7.0), 1.0, [0, 0, 255]);
        assert_eq!(f.pixel(0, 7), [0, 0, 255]);
        assert_eq!(f.rgb.len(), 10 * 8 * 3);
    }
}
