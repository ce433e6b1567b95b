//! The depth behind a pixel: the mean of the valid depths in a 4 × 4 window around it, as the
//! thesis's system reads the point cloud (§6.4) to tame stereo noise.

/// Side of the depth window, pixels.
pub const WINDOW: u32 = 4;

/// Mean depth in metres of the valid (non-zero, finite, positive) pixels of the 4 × 4 window
/// centred on (u, v), optionally only those inside `keep` (the berry's mask, so a window on
/// the berry's edge does not average in the leaves behind it). None when no pixel is valid.
pub fn window_depth_m(
    depth_m: &dyn Fn(u32, u32) -> Option<f32>,
    width: u32,
    height: u32,
    u: f64,
    v: f64,
    keep: Option<&dyn Fn(u32, u32) -> bool>,
) -> Option<f64> {
    if !u.is_finite() || !v.is_finite() {
        return None;
    }
    let x0 = u.round() as i64 - (WINDOW / 2) as i64;
    let y0 = v.round() as i64 - (WINDOW / 2) as i64;
    let (mut sum, mut n) = (0.0f64, 0u32);
    for y in y0..y0 + WINDOW as i64 {
        for x in x0..x0 + WINDOW as i64 {
            if x < 0 || y < 0 || x >= width as i64 || y >= height as i64 {
                continue;
            }
            let (x, y) = (x as u32, y as u32);
            if keep.is_some_and(|k| !k(x, y)) {
                continue;
            }
            if let Some(d) = depth_m(x, y).filter(|d| d.is_finite() && *d > 0.0) {
                sum += d as f64;
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// Depth in metres of a 16UC1 (millimetres) pixel; 0 means no depth.
pub fn depth_16uc1(data: &[u16], width: u32) -> impl Fn(u32, u32) -> Option<f32> + '_ {
    move |x, y| {
        let d = *data.get((y * width + x) as usize)?;
        (d > 0).then(|| d as f32 / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_averages_valid_pixels_only() {
        let (w, h) = (10u32, 10u32);
        let mut data = vec![300u16; (w * h) as usize];
        data[(5 * w + 5) as usize] = 0;
        data[(4 * w + 4) as usize] = 340;
        let f = depth_16uc1(&data, w);
        let d = window_depth_m(&f, w, h, 5.0, 5.0, None).unwrap();
        // 15 valid pixels: 14 at 0.30 and one at 0.34.
        assert!((d - (14.0 * 0.30 + 0.34) / 15.0).abs() < 1e-6, "{d}");
        let none = vec![0u16; (w * h) as usize];
        let f = depth_16uc1(&none, w);
        assert_eq!(window_depth_m(&f, w, h, 5.0, 5.0, None), None);
        assert_eq!(window_depth_m(&f, w, h, f64::NAN, 5.0, None), None);
    }

    #[test]
    fn the_mask_keeps_background_out_and_edges_clip() {
        let (w, h) = (8u32, 8u32);
        let data: Vec<u16> = (0..w * h)
            .map(|i| if i % w < 4 { 250 } else { 900 })
            .collect();
        let f = depth_16uc1(&data, w);
        let keep = |x: u32, _y: u32| x < 4;
        let d = window_depth_m(&f, w, h, 4.0, 4.0, Some(&keep)).unwrap();
        assert!((d - 0.25).abs() < 1e-6);
        assert!(window_depth_m(&f, w, h, 0.0, 0.0, None).is_some());
    }
}
