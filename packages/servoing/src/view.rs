//! The image the accuracy model looks at: a square crop of the colour image (and of the
//! aligned depth, for RGB-D models) around where the spectrometer aims, as the grid-scan data
//! set saves it (`sim::gridscan`).

use crate::{Result, ServoError};

/// Side of the crop, pixels (the data set's `VIEW_SIZE`).
pub const VIEW_SIDE: u32 = 96;

/// The depth channel of RGB-D accuracy models is z-depth around the camera's distance to the
/// widest region (ρ = 28 cm): `(clamp((z − 0.28) / 0.05, −1, 1) + 1) / 2`, quantised to 1/255
/// as training stored it (training/accuracy_model/train.py); no return reads as far (1).
pub const DEPTH_CENTRE_M: f64 = crate::RHO;
pub const DEPTH_HALF_RANGE_M: f64 = 0.05;

/// A square RGB8 image, rows top to bottom, 3 bytes per pixel, with optionally the aligned
/// depth of the same pixels in millimetres (0: no return).
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub side: u32,
    pub rgb: Vec<u8>,
    pub depth_mm: Option<Vec<u16>>,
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
        Ok(View {
            side,
            rgb,
            depth_mm: None,
        })
    }

    /// The same view with its aligned depth (millimetres, one per pixel).
    pub fn with_depth(mut self, depth_mm: Vec<u16>) -> Result<View> {
        let want = self.side as usize * self.side as usize;
        if depth_mm.len() != want {
            return Err(ServoError::Model(format!(
                "view of side {} needs {want} depth values, got {}",
                self.side,
                depth_mm.len()
            )));
        }
        self.depth_mm = Some(depth_mm);
        Ok(self)
    }

    /// The model's depth channel value for one depth pixel.
    pub fn depth_channel(mm: u16) -> f32 {
        if mm == 0 {
            return 1.0;
        }
        let c = ((mm as f64 / 1000.0 - DEPTH_CENTRE_M) / DEPTH_HALF_RANGE_M).clamp(-1.0, 1.0);
        // Python's np.round: half to even.
        (((c + 1.0) / 2.0 * 255.0).round_ties_even() / 255.0) as f32
    }

    /// The `side`×`side` crop of a `width`×`height` z-depth image in metres centred on
    /// `centre`, rounded as [`View::crop`], in the millimetres of the aligned depth topic
    /// (`camera::depth_m_to_mm`); outside the image, and wherever there is no depth, reads 0.
    pub fn crop_depth_m(
        depth_m: &[f32],
        width: u32,
        height: u32,
        centre: (f64, f64),
        side: u32,
    ) -> Result<Vec<u16>> {
        let crop = crop_pixels(
            depth_m,
            1,
            width,
            height,
            centre,
            side,
            "depth image",
            "values",
        )?;
        Ok(crop
            .into_iter()
            .map(|z| camera::depth_m_to_mm(z, 0.0, f32::MAX))
            .collect())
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
        let out = crop_pixels(
            rgb,
            3,
            width,
            height,
            centre,
            side,
            "colour image",
            "RGB bytes",
        )?;
        View::new(side, out)
    }
}

/// The crop both kinds of view share: `channels` values per pixel, zero outside the image.
#[allow(clippy::too_many_arguments)]
fn crop_pixels<T: Copy + Default>(
    src: &[T],
    channels: usize,
    width: u32,
    height: u32,
    centre: (f64, f64),
    side: u32,
    what: &str,
    unit: &str,
) -> Result<Vec<T>> {
    let (w, h) = (width as usize, height as usize);
    if src.len() != w * h * channels {
        return Err(ServoError::Robot(format!(
            "{what} {width}x{height} needs {} {unit}, got {}",
            w * h * channels,
            src.len()
        )));
    }
    if !(centre.0.is_finite() && centre.1.is_finite()) {
        return Err(ServoError::Robot(format!(
            "crop centre {centre:?} is not finite"
        )));
    }
    let x0 = (centre.0 - side as f64 / 2.0).round() as i64;
    let y0 = (centre.1 - side as f64 / 2.0).round() as i64;
    let side = side as usize;
    let mut out = vec![T::default(); side * side * channels];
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
            let s = (sy as usize * w + sx as usize) * channels;
            let d = (y as usize * side + x as usize) * channels;
            out[d..d + channels].copy_from_slice(&src[s..s + channels]);
        }
    }
    Ok(out)
}

/// The accuracy model's view of one camera frame: the colour crop of side [`VIEW_SIDE`]
/// around where the strip of light's axis meets the image at `rho` ([`view_centre`]), with
/// the crop of the aligned depth (metres, `width`×`height`) when there is one. The grid-scan
/// data set (training, `sim::gridscan`) and the servo node (run time) both make their views
/// here, so the model is served the pixels it was trained on.
pub fn frame_view(
    rgb: &[u8],
    depth_m: Option<&[f32]>,
    (width, height): (u32, u32),
    (cx, cy, fy): (f64, f64, f64),
    projector_below_camera: f64,
    rho: f64,
) -> Result<View> {
    let centre = view_centre(cx, cy, fy, projector_below_camera, rho);
    // The model never saw padding: a crop that leaves the image is refused, not filled.
    if centre.0.is_finite() && centre.1.is_finite() {
        let half = VIEW_SIDE as f64 / 2.0;
        let (x0, y0) = (
            (centre.0 - half).round() as i64,
            (centre.1 - half).round() as i64,
        );
        let side = VIEW_SIDE as i64;
        if x0 < 0 || y0 < 0 || x0 + side > width as i64 || y0 + side > height as i64 {
            return Err(ServoError::Perception(format!(
                "the accuracy model's {VIEW_SIDE}x{VIEW_SIDE} view at pixel ({:.0}, {:.0}) leaves the {width}x{height} colour image (columns {x0}..{}, rows {y0}..{}); check camera_info and the projector offset",
                centre.0,
                centre.1,
                x0 + side,
                y0 + side
            )));
        }
    }
    let view = View::crop(rgb, width, height, centre, VIEW_SIDE)?;
    match depth_m {
        Some(depth) => {
            view.with_depth(View::crop_depth_m(depth, width, height, centre, VIEW_SIDE)?)
        }
        None => Ok(view),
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
    fn a_view_that_leaves_the_image_is_refused_with_its_reason() {
        let (w, h) = (640u32, 480u32);
        let rgb = vec![90u8; (w * h * 3) as usize];
        // The D435's principal point and 3 cm below at rho: inside.
        assert!(frame_view(&rgb, None, (w, h), (320.0, 240.0, 615.0), 0.03, 0.28).is_ok());
        // A principal point near the bottom edge (a wrong camera_info): refused, not padded.
        let e = frame_view(&rgb, None, (w, h), (320.0, 470.0, 615.0), 0.03, 0.28).unwrap_err();
        assert!(
            matches!(&e, ServoError::Perception(m) if m.contains("leaves the 640x480")),
            "{e}"
        );
        let small = vec![0u8; 80 * 60 * 3];
        assert!(frame_view(&small, None, (80, 60), (40.0, 30.0, 60.0), 0.03, 0.28).is_err());
    }

    #[test]
    fn bad_images_are_errors() {
        assert!(View::crop(&[0; 5], 4, 3, (1.0, 1.0), 2).is_err());
        assert!(View::crop(&[0; 36], 4, 3, (f64::NAN, 1.0), 2).is_err());
        assert!(View::new(2, vec![0; 11]).is_err());
        assert!(View::new(0, vec![]).is_err());
    }

    #[test]
    fn depth_crop_and_channel_match_the_training_encoding() {
        let depth: Vec<f32> = (0..12).map(|i| 0.270 + i as f32 * 0.001).collect();
        let d = View::crop_depth_m(&depth, 4, 3, (2.0, 1.5), 2).unwrap();
        assert_eq!(d, [275, 276, 279, 280]);
        assert_eq!(
            View::crop_depth_m(&depth, 4, 3, (0.0, 0.0), 2).unwrap(),
            [0, 0, 0, 270]
        );
        assert!(View::crop_depth_m(&depth[..5], 4, 3, (1.0, 1.0), 2).is_err());
        // No depth (NaN) reads 0 like outside the image.
        let mut holes = depth.clone();
        holes[5] = f32::NAN;
        assert_eq!(
            View::crop_depth_m(&holes, 4, 3, (2.0, 1.5), 2).unwrap(),
            [0, 276, 279, 280]
        );
        // rho itself sits mid-range; 23 cm and nearer clip to 0, 33 cm and beyond (and no
        // return) to 1; 30 cm: (0.4 + 1) / 2 * 255 = 178.5, even-rounded to 178.
        let q = |n: u8| (n as f64 / 255.0) as f32;
        assert_eq!(View::depth_channel(280), q(128));
        assert_eq!(View::depth_channel(200), 0.0);
        assert_eq!(View::depth_channel(400), 1.0);
        assert_eq!(View::depth_channel(0), 1.0);
        assert_eq!(View::depth_channel(300), q(178));
        let v = View::new(2, vec![0; 12]).unwrap();
        assert!(v.clone().with_depth(vec![0; 3]).is_err());
        assert_eq!(
            v.with_depth(vec![280; 4]).unwrap().depth_mm.unwrap().len(),
            4
        );
    }

    #[test]
    fn centre_sits_below_principal_point() {
        let (u, v) = view_centre(320.0, 240.0, 600.0, 0.028, 0.28);
        assert_eq!(u, 320.0);
        assert!((v - 300.0).abs() < 1e-9);
    }
}
