//! The widest region of a berry: ContourMax (thesis §4.4.1) on a mask, and the expanded-box
//! crop the learned regressor reads (§4.4.2).

use image::RgbImage;

use crate::Mask;

/// Crops are resized to this square (the regressor's input).
pub const CROP_SIZE: u32 = 224;
/// The crop is the berry's box grown by this factor about its centre and made square, so a
/// partly detected berry is still whole inside it.
pub const CROP_EXPANSION: f64 = 1.4;

/// ContourMax: over every image row of the outer contour, the span between its extreme x
/// coordinates; the widest span's row, at the middle of the span. The first (topmost) of
/// equally wide rows wins, as in the thesis's loop that updates only on a wider segment.
pub fn contour_max(contour: &[(u32, u32)]) -> Option<[f64; 2]> {
    let mut rows: std::collections::BTreeMap<u32, (u32, u32)> = Default::default();
    for &(x, y) in contour {
        let e = rows.entry(y).or_insert((x, x));
        e.0 = e.0.min(x);
        e.1 = e.1.max(x);
    }
    let mut best: Option<(u32, u32, u32)> = None;
    for (&y, &(lo, hi)) in &rows {
        if best.is_none_or(|(_, blo, bhi)| hi - lo > bhi - blo) {
            best = Some((y, lo, hi));
        }
    }
    best.map(|(y, lo, hi)| [(lo as f64 + hi as f64) / 2.0, y as f64])
}

/// ContourMax on the outer contour of a mask's largest component.
pub fn contour_max_of_mask(mask: &Mask) -> Option<[f64; 2]> {
    contour_max(&mask.largest_component().contour())
}

/// The square, expanded box around a detection and its mapping to crop coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExpandedBox {
    pub x0: i64,
    pub y0: i64,
    pub side: f64,
}

impl ExpandedBox {
    /// From a box (x, y, w, h) in image pixels.
    pub fn of(bbox: [f64; 4]) -> ExpandedBox {
        let (cx, cy) = (bbox[0] + bbox[2] / 2.0, bbox[1] + bbox[3] / 2.0);
        let side = (bbox[2].max(bbox[3]) * CROP_EXPANSION).max(8.0);
        ExpandedBox {
            x0: (cx - side / 2.0).round() as i64,
            y0: (cy - side / 2.0).round() as i64,
            side,
        }
    }

    /// Image pixel -> normalised crop coordinates ([0, 1] inside).
    pub fn normalise(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] - self.x0 as f64) / self.side,
            (p[1] - self.y0 as f64) / self.side,
        ]
    }

    /// Normalised crop coordinates -> image pixel.
    pub fn to_image(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.x0 as f64 + p[0] * self.side,
            self.y0 as f64 + p[1] * self.side,
        ]
    }

    /// The crop, black outside the image, resized to CROP_SIZE square.
    pub fn crop(&self, rgb: &RgbImage) -> RgbImage {
        let side_px = (self.side.round() as u32).max(1);
        let mut square = RgbImage::new(side_px, side_px);
        for y in 0..side_px {
            for x in 0..side_px {
                let (sx, sy) = (self.x0 + x as i64, self.y0 + y as i64);
                if sx >= 0 && sy >= 0 && (sx as u32) < rgb.width() && (sy as u32) < rgb.height() {
                    square.put_pixel(x, y, *rgb.get_pixel(sx as u32, sy as u32));
                }
            }
        }
        image::imageops::resize(
            &square,
            CROP_SIZE,
            CROP_SIZE,
            image::imageops::FilterType::Triangle,
        )
    }
}

/// The regressor's input tensor (1 × 3 × 224 × 224, RGB in [0, 1]) from a crop.
pub fn crop_tensor(crop: &RgbImage) -> Vec<f32> {
    let plane = (crop.width() * crop.height()) as usize;
    let mut out = vec![0.0f32; plane * 3];
    for (i, p) in crop.pixels().enumerate() {
        for c in 0..3 {
            out[c * plane + i] = p.0[c] as f32 / 255.0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contour_max_finds_the_widest_row_of_a_pear() {
        // A shape 10 wide at rows 5..7, narrower elsewhere.
        let mut contour = vec![];
        for y in 0..12u32 {
            let half = if (5..8).contains(&y) { 5 } else { 2 };
            contour.push((20 - half, y));
            contour.push((20 + half, y));
        }
        assert_eq!(contour_max(&contour), Some([20.0, 5.0]));
        assert_eq!(contour_max(&[]), None);
    }

    #[test]
    fn contour_max_of_a_disc_is_its_centre_row() {
        let mut px = vec![];
        for y in 0..41i64 {
            for x in 0..41i64 {
                if (x - 20).pow(2) + (y - 20).pow(2) <= 400 {
                    px.push((x as u32 + 100, y as u32 + 50));
                }
            }
        }
        let w = contour_max_of_mask(&Mask::from_pixels(&px)).unwrap();
        assert_eq!(w, [120.0, 70.0]);
    }

    #[test]
    fn the_expanded_box_maps_both_ways_and_crops_to_224() {
        let b = ExpandedBox::of([100.0, 100.0, 50.0, 40.0]);
        assert_eq!(b.side, 70.0);
        let p = [125.0, 120.0];
        let n = b.normalise(p);
        assert!((n[0] - 0.5).abs() < 0.01 && (n[1] - 0.5).abs() < 0.01);
        let back = b.to_image(n);
        assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9);
        let img = RgbImage::from_pixel(640, 480, image::Rgb([10, 200, 30]));
        let crop = b.crop(&img);
        assert_eq!(crop.dimensions(), (CROP_SIZE, CROP_SIZE));
        assert_eq!(crop.get_pixel(112, 112).0, [10, 200, 30]);
        // Partly outside the image: black there.
        let edge = ExpandedBox::of([0.0, 0.0, 20.0, 20.0]).crop(&img);
        assert_eq!(edge.get_pixel(0, 0).0, [0, 0, 0]);
        let t = crop_tensor(&crop);
        assert_eq!(t.len(), 3 * 224 * 224);
        assert!((t[224 * 224] - 200.0 / 255.0).abs() < 1e-6);
    }
}
