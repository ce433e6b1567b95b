//! The ultralytics letterbox (`LetterBox(auto=False, center=True)`, padding 114, bilinear
//! resize with OpenCV's half-pixel convention) into a CHW float tensor in [0, 1].
//!
//! Channel order is what the model saw in training: a 3-channel model gets R, G, B (ultralytics
//! flips OpenCV's BGR for 3 channels only); a 4-channel model gets B, G, R, D, where D is the
//! depth clipped beyond [`DEPTH_CLIP_M`] quantised to 8 bits exactly as the data set exporter
//! writes the alpha channel (0 = no depth or beyond the clip).

use crate::VisionError;

/// Depth beyond this is cut from the RGB-D input (thesis §5.1, MaskRCNN-D).
pub const DEPTH_CLIP_M: f32 = 0.30;
const PAD: f32 = 114.0;

/// How image pixels map into the square model input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    pub size: u32,
    pub scale: f64,
    pub left: u32,
    pub top: u32,
    pub image_width: u32,
    pub image_height: u32,
}

impl Letterbox {
    pub fn new(image_width: u32, image_height: u32, size: u32) -> Letterbox {
        let scale = (size as f64 / image_height as f64).min(size as f64 / image_width as f64);
        let new_w = ((image_width as f64 * scale).round() as u32).max(1);
        let new_h = ((image_height as f64 * scale).round() as u32).max(1);
        let dw = (size - new_w) as f64 / 2.0;
        let dh = (size - new_h) as f64 / 2.0;
        Letterbox {
            size,
            scale,
            left: (dw - 0.1).round().max(0.0) as u32,
            top: (dh - 0.1).round().max(0.0) as u32,
            image_width,
            image_height,
        }
    }

    /// Resized content size inside the square.
    pub fn content(&self) -> (u32, u32) {
        (
            ((self.image_width as f64 * self.scale).round() as u32).max(1),
            ((self.image_height as f64 * self.scale).round() as u32).max(1),
        )
    }

    /// Model-input coordinates of an image point.
    pub fn to_input(&self, x: f64, y: f64) -> (f64, f64) {
        (
            x * self.scale + self.left as f64,
            y * self.scale + self.top as f64,
        )
    }

    /// Image coordinates of a model-input point.
    pub fn to_image(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.left as f64) / self.scale,
            (y - self.top as f64) / self.scale,
        )
    }
}

/// The 8-bit depth channel of the RGB-D models, from depth in metres (NaN or <= 0: none).
pub fn depth_channel(d: f32) -> u8 {
    // The exporter wrote millimetre depth quantised this way; round to mm first to match it.
    let d = (d * 1000.0).round() / 1000.0;
    if d.is_finite() && d > 0.0 && d <= DEPTH_CLIP_M {
        (d / DEPTH_CLIP_M * 255.0).round() as u8
    } else {
        0
    }
}

/// Millimetres up to the clip: [`depth_channel`] of every whole millimetre.
const LUT_MM: usize = 300;

/// [`depth_channel`] by table (the exporter quantised depth to millimetres, so the table holds
/// every value it can give): the same bytes at a fraction of the cost over a whole frame.
fn depth_channel_by_table(lut: &[u8; LUT_MM + 1], d: f32) -> u8 {
    let mm = d * 1000.0;
    // Whole millimetres by `round_half_up` (the same as `f32::round` from 0.5 on); below 0.5
    // mm, and NaN, no depth.
    if mm >= 0.5 && mm < LUT_MM as f32 + 0.5 {
        lut[round_half_up(mm) as usize]
    } else {
        0
    }
}

/// `x.round()` for x >= 0 (half away from zero) by a truncating cast: an instruction, where
/// `f32::round` is a library call on baseline x86-64. Exact for every x >= 0.5 (below it, x +
/// 0.5 can round up to 1 in f32).
#[inline(always)]
fn round_half_up(x: f32) -> f32 {
    ((x + 0.5) as u32) as f32
}

fn depth_table() -> &'static [u8; LUT_MM + 1] {
    static TABLE: std::sync::OnceLock<[u8; LUT_MM + 1]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(|mm| depth_channel(mm as f32 / 1000.0)))
}

/// Bilinear sample of the four neighbours, rounded to a byte as OpenCV's 8-bit resize does
/// (the model was trained on those bytes), scaled to 0..1.
#[inline(always)]
fn bilinear(a: f32, b: f32, c: f32, d: f32, fx: f32, fy: f32) -> f32 {
    let top = a + (b - a) * fx;
    let bottom = c + (d - c) * fx;
    // A blend of bytes is >= 0: `round_half_up` differs from `round` only at the one float
    // just below 0.5, by one grey level (OpenCV's fixed-point resize differs by more).
    round_half_up(top + (bottom - top) * fy) / 255.0
}

/// Input tensor (1 × C × S × S, row-major) for an rgb8 image and, for 4-channel models,
/// aligned depth in metres (NaN where there is none).
pub fn tensor(
    rgb: &[u8],
    depth_m: Option<&[f32]>,
    width: u32,
    height: u32,
    size: u32,
    channels: usize,
) -> Result<(Vec<f32>, Letterbox), VisionError> {
    let pixels = width as usize * height as usize;
    if rgb.len() != pixels * 3 || width == 0 || height == 0 {
        return Err(VisionError::ImageSize {
            width,
            height,
            channels: 3,
            expected: pixels * 3,
            got: rgb.len(),
        });
    }
    if channels == 4 {
        match depth_m {
            Some(d) if d.len() == pixels => {}
            Some(d) => {
                return Err(VisionError::ImageSize {
                    width,
                    height,
                    channels: 1,
                    expected: pixels,
                    got: d.len(),
                });
            }
            None => return Err(VisionError::Layout("a 4-channel model needs depth".into())),
        }
    } else if channels != 3 {
        return Err(VisionError::Layout(format!(
            "models with {channels} input channels are not supported (3: RGB, 4: RGB-D)"
        )));
    }
    let lb = Letterbox::new(width, height, size);
    let (cw, ch) = lb.content();
    let s = size as usize;
    let plane = s * s;
    let mut out = vec![PAD / 255.0; plane * channels];
    // Separable bilinear weights, OpenCV INTER_LINEAR: src = (dst + 0.5) / scale - 0.5.
    let axis = |dst: u32, dst_len: u32, src_len: u32| -> (usize, usize, f32) {
        let ratio = src_len as f64 / dst_len as f64;
        let src = ((dst as f64 + 0.5) * ratio - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(src_len as usize - 1);
        let i1 = (i0 + 1).min(src_len as usize - 1);
        (i0, i1, (src - i0 as f64) as f32)
    };
    let xs: Vec<_> = (0..cw).map(|x| axis(x, cw, width)).collect();
    let depth8: Option<Vec<u8>> = depth_m.filter(|_| channels == 4).map(|d| {
        let lut = depth_table();
        d.iter().map(|&v| depth_channel_by_table(lut, v)).collect()
    });
    let w = width as usize;
    for y in 0..ch {
        let (y0, y1, fy) = axis(y, ch, height);
        let (r0, r1) = (y0 * w, y1 * w);
        let row = (y + lb.top) as usize * s + lb.left as usize;
        for (x, &(x0, x1, fx)) in xs.iter().enumerate() {
            let at = row + x;
            let (i00, i01, i10, i11) = (r0 + x0, r0 + x1, r1 + x0, r1 + x1);
            let channel = |k: usize| {
                bilinear(
                    rgb[i00 * 3 + k] as f32,
                    rgb[i01 * 3 + k] as f32,
                    rgb[i10 * 3 + k] as f32,
                    rgb[i11 * 3 + k] as f32,
                    fx,
                    fy,
                )
            };
            let (r, g, b) = (channel(0), channel(1), channel(2));
            match &depth8 {
                None => {
                    out[at] = r;
                    out[plane + at] = g;
                    out[2 * plane + at] = b;
                }
                Some(d8) => {
                    out[at] = b;
                    out[plane + at] = g;
                    out[2 * plane + at] = r;
                    out[3 * plane + at] = bilinear(
                        d8[i00] as f32,
                        d8[i01] as f32,
                        d8[i10] as f32,
                        d8[i11] as f32,
                        fx,
                        fy,
                    );
                }
            }
        }
    }
    Ok((out, lb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_depth_table_gives_the_bytes_of_the_formula() {
        let lut = depth_table();
        let mut d = -0.01f32;
        while d < 0.32 {
            assert_eq!(depth_channel_by_table(lut, d), depth_channel(d), "{d}");
            d += 0.000_037;
        }
        for d in [
            f32::NAN,
            f32::INFINITY,
            -0.0,
            0.0,
            0.0004,
            0.0005,
            0.2995,
            0.3,
            0.3004,
            0.3005,
            9.0,
        ] {
            assert_eq!(depth_channel_by_table(lut, d), depth_channel(d), "{d}");
        }
    }

    #[test]
    fn the_fast_rounding_is_round_from_a_half_on() {
        let mut x = 0.5f32;
        while x < 400.0 {
            assert_eq!(round_half_up(x), x.round(), "{x}");
            // Ties and the floats either side of them.
            let tie = x.floor() + 0.5;
            let near = [
                tie,
                f32::from_bits(tie.to_bits() - 1),
                f32::from_bits(tie.to_bits() + 1),
            ];
            for t in near.into_iter().filter(|&t| t >= 0.5) {
                assert_eq!(round_half_up(t), t.round(), "{t}");
            }
            x += 0.013;
        }
    }

    #[test]
    fn a_vga_image_lands_in_the_middle_of_the_square() {
        let lb = Letterbox::new(640, 480, 320);
        assert_eq!((lb.scale, lb.left, lb.top), (0.5, 0, 40));
        assert_eq!(lb.content(), (320, 240));
        let (x, y) = lb.to_input(100.0, 200.0);
        assert_eq!((x, y), (50.0, 140.0));
        assert_eq!(lb.to_image(x, y), (100.0, 200.0));
    }

    #[test]
    fn channels_are_rgb_for_three_and_bgrd_for_four() {
        let (w, h) = (4, 4);
        let rgb: Vec<u8> = (0..w * h).flat_map(|_| [200u8, 100, 50]).collect();
        let depth = vec![0.150f32; (w * h) as usize];
        let (t3, lb) = tensor(&rgb, None, w, h, 4, 3).unwrap();
        assert_eq!(lb.top, 0);
        assert_eq!(t3[0], 200.0 / 255.0);
        assert_eq!(t3[16], 100.0 / 255.0);
        assert_eq!(t3[32], 50.0 / 255.0);
        let (t4, _) = tensor(&rgb, Some(&depth), w, h, 4, 4).unwrap();
        assert_eq!(t4[0], 50.0 / 255.0);
        assert_eq!(t4[32], 200.0 / 255.0);
        assert_eq!(t4[48], depth_channel(0.150) as f32 / 255.0);
        assert_eq!(depth_channel(0.150), 128);
        assert_eq!(depth_channel(0.301), 0);
        assert_eq!(depth_channel(0.0), 0);
        assert_eq!(depth_channel(f32::NAN), 0);
    }

    #[test]
    fn padding_is_114_and_wrong_sizes_are_errors() {
        let rgb = vec![0u8; 8 * 4 * 3];
        let (t, lb) = tensor(&rgb, None, 8, 4, 8, 3).unwrap();
        assert_eq!(lb.top, 2);
        assert_eq!(t[0], 114.0 / 255.0);
        assert_eq!(t[2 * 8], 0.0);
        assert!(tensor(&rgb[1..], None, 8, 4, 8, 3).is_err());
        assert!(tensor(&rgb, None, 8, 4, 8, 4).is_err());
        assert!(tensor(&rgb, Some(&[0.0f32; 3]), 8, 4, 8, 4).is_err());
        assert!(tensor(&rgb, None, 8, 4, 8, 2).is_err());
    }

    #[test]
    fn halving_averages_two_by_two_blocks() {
        let (w, h) = (4, 2);
        let rgb: Vec<u8> = [10u8, 30, 50, 70, 20, 40, 60, 80]
            .iter()
            .flat_map(|&v| [v, v, v])
            .collect();
        let (t, lb) = tensor(&rgb, None, w, h, 2, 3).unwrap();
        assert_eq!(lb.scale, 0.5);
        // Content is 2 x 1 at row 0 (top pad rounds to 0).
        assert_eq!(lb.top, 0);
        assert_eq!(t[0], 25.0 / 255.0);
        assert_eq!(t[1], 65.0 / 255.0);
    }
}
