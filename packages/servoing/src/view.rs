//! The image the accuracy model looks at: a square RGB crop of the colour image around where
//! the spectrometer aims, as the grid-scan data set saves it (`sim::gridscan`).

use crate::{Result, ServoError};

/// Side of the crop, pixels (the data set's `VIEW_SIZE`).
pub const VIEW_SIDE: u32 = 96;

/// A square RGB8 image, rows top to bottom, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub side: u32,
    pub rgb: Vec<u8>,
}

impl View {
    /// A checked view from raw RGB8 bytes.
    pub fn new(side: u32, rgb: Vec<u8>) -> Result<View> {
        let want = side as usize * side as usize * 3;
        if side == 0 || rgb.len() != want {
            return Err(ServoError::Model(format!(
                "view of side {side} needs {want} RGB bytes, got {}",
                rgb.len()
            )));
        }
        Ok(View { side, rgb })
    }

    /// The `side`×`side` crop of a `width`×`height` RGB8 image centred on pixel `centre`
    /// (rounded as the data set does); outside the image reads black.
    pub fn crop(
        rgb: &[u8],
        width: u32,
        height: u32,
        centre: (f64, f64),
        side: u32,
    ) -> Result<View> {
        let (w, h) = (width as usize, height as usize);
        if rgb.len() != w * h * 3 {
            return Err(ServoError::Robot(format!(
                "colour image {width}x{height} needs {} RGB bytes, got {}",
                w * h * 3,
                rgb.len()
            )));
        }
        if !(centre.0.is_finite() && centre.1.is_finite()) {
            return Err(ServoError::Robot(format!(
                "crop centre {centre:?} is not finite"
            )));
        }
        let x0 = (centre.0 - side as f64 / 2.0).round() as i64;
        let y0 = (centre.1 - side as f64 / 2.0).round() as i64;
        let mut out = vec![0u8; side as usize * side as usize * 3];
        for y in 0..side as i64 {
            let sy = y0 + y;
            if sy < 0 || sy >= h as i64 {
                continue;
            }
            for x in 0..side as i64 {
                let sx = x0 + x;
                if sx < 0 || sx >= w as i64 {
                    continue;
                }
                let s = (sy as usize * w + sx as usize) * 3;
                let d = (y as usize * side as usize + x as usize) * 3;
                out[d..d + 3].copy_from_slice(&rgb[s..s + 3]);
            }
        }
        View::new(side, out)
    }
}

/// Pixel the crop centres on: where the strip of light's axis meets the image plane at `rho`.
/// The projector sits `projector_below_camera` metres below the camera (optical y, down
/// positive: the URDF's camera-to-projector offset), so the point is that far below the
/// principal point, scaled by `fy / rho`.
pub fn view_centre(cx: f64, cy: f64, fy: f64, projector_below_camera: f64, rho: f64) -> (f64, f64) {
    (cx, cy + fy * projector_below_camera / rho)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_copies_inside_and_blacks_outside() {
        // 4x3 image whose red channel is the pixel index.
        let rgb: Vec<u8> = (0..12).flat_map(|i| [i as u8, 0, 7]).collect();
        let v = View::crop(&rgb, 4, 3, (0.0, 0.0), 2).unwrap();
        // Centre (0,0), side 2: x0 = y0 = -1, so only the bottom-right pixel is inside.
        assert_eq!(v.rgb[..9], [0; 9]);
        assert_eq!(v.rgb[9..12], [0, 0, 7]);
        let v = View::crop(&rgb, 4, 3, (2.0, 1.5), 2).unwrap();
        // x0 = 1, y0 = round(0.5) = 1 (half away from zero): pixels (1,1),(2,1),(1,2),(2,2).
        assert_eq!([v.rgb[0], v.rgb[3], v.rgb[6], v.rgb[9]], [5, 6, 9, 10]);
    }

    #[test]
    fn bad_images_are_errors() {
        assert!(View::crop(&[0; 5], 4, 3, (1.0, 1.0), 2).is_err());
        assert!(View::crop(&[0; 36], 4, 3, (f64::NAN, 1.0), 2).is_err());
        assert!(View::new(2, vec![0; 11]).is_err());
        assert!(View::new(0, vec![]).is_err());
    }

    #[test]
    fn centre_sits_below_principal_point() {
        let (u, v) = view_centre(320.0, 240.0, 600.0, 0.028, 0.28);
        assert_eq!(u, 320.0);
        assert!((v - 300.0).abs() < 1e-9);
    }
}
