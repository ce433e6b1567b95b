//! `sensor_msgs/Image` as the RealSense wrapper publishes it, and checked decoding of what a
//! subscriber receives.

use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::Header;

use crate::ImageError;

/// Depth unit of a `16UC1` RealSense image: one count is one millimetre.
pub const DEPTH_UNIT_M: f64 = 0.001;

/// The encodings this crate reads (names as in `sensor_msgs/image_encodings.hpp`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// `rgb8`: 3 x u8, R G B (the D435 colour stream).
    Rgb8,
    /// `bgr8`: 3 x u8, B G R (OpenCV's order; what image_transport decompresses to).
    Bgr8,
    /// `mono8`: 1 x u8.
    Mono8,
    /// `16UC1`: 1 x u16 little endian, depth in millimetres, 0 = no data (realsense-ros).
    Depth16UC1,
    /// `32FC1`: 1 x f32 little endian, depth in metres, NaN / inf / <= 0 = no data (REP 118).
    Depth32FC1,
}

const SUPPORTED: &str = "rgb8, bgr8, mono8, 16UC1, 32FC1";

impl Encoding {
    /// Parse the `encoding` field (exact, case-sensitive, like `image_encodings`).
    pub fn from_ros(s: &str) -> Result<Self, ImageError> {
        Ok(match s {
            "rgb8" => Encoding::Rgb8,
            "bgr8" => Encoding::Bgr8,
            "mono8" => Encoding::Mono8,
            "16UC1" => Encoding::Depth16UC1,
            "32FC1" => Encoding::Depth32FC1,
            _ => {
                return Err(ImageError::UnsupportedEncoding {
                    encoding: s.to_string(),
                    supported: SUPPORTED,
                });
            }
        })
    }

    /// The `encoding` string.
    pub fn as_ros(self) -> &'static str {
        match self {
            Encoding::Rgb8 => "rgb8",
            Encoding::Bgr8 => "bgr8",
            Encoding::Mono8 => "mono8",
            Encoding::Depth16UC1 => "16UC1",
            Encoding::Depth32FC1 => "32FC1",
        }
    }

    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Encoding::Rgb8 | Encoding::Bgr8 => 3,
            Encoding::Mono8 => 1,
            Encoding::Depth16UC1 => 2,
            Encoding::Depth32FC1 => 4,
        }
    }

    /// Whether this is a depth encoding.
    pub fn is_depth(self) -> bool {
        matches!(self, Encoding::Depth16UC1 | Encoding::Depth32FC1)
    }
}

/// Pixels of a decoded image, tightly packed, row-major.
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// R G B per pixel (`rgb8`, and `bgr8` reordered).
    Rgb8(Vec<u8>),
    /// One byte per pixel (`mono8`).
    Mono8(Vec<u8>),
    /// Metres per pixel, `NaN` where there is no data (`16UC1` 0, `32FC1` NaN / inf / <= 0).
    DepthM(Vec<f32>),
}

/// A checked, decoded `sensor_msgs/Image`.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedImage {
    pub width: u32,
    pub height: u32,
    /// The encoding the message had.
    pub encoding: Encoding,
    pub pixels: Pixels,
}

impl DecodedImage {
    /// RGB bytes (3 per pixel), if this is a colour image.
    pub fn rgb8(&self) -> Option<&[u8]> {
        match &self.pixels {
            Pixels::Rgb8(d) => Some(d),
            _ => None,
        }
    }

    /// Grey bytes, if this is a `mono8` image.
    pub fn mono8(&self) -> Option<&[u8]> {
        match &self.pixels {
            Pixels::Mono8(d) => Some(d),
            _ => None,
        }
    }

    /// Depth in metres (NaN = no data), if this is a depth image.
    pub fn depth_m(&self) -> Option<&[f32]> {
        match &self.pixels {
            Pixels::DepthM(d) => Some(d),
            _ => None,
        }
    }

    /// Depth in metres at pixel `(u, v)`; `None` outside the image, where there is no data, or
    /// when this is not a depth image.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.depth_m()?[v as usize * self.width as usize + u as usize];
        d.is_finite().then_some(d)
    }

    /// `[r, g, b]` at pixel `(u, v)` of a colour image.
    pub fn rgb_at(&self, u: u32, v: u32) -> Option<[u8; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let i = 3 * (v as usize * self.width as usize + u as usize);
        let d = self.rgb8()?;
        Some([d[i], d[i + 1], d[i + 2]])
    }
}

fn expected_len(width: u32, height: u32, channels: u64) -> u64 {
    u64::from(width) * u64::from(height) * channels
}

/// `step` of a tightly packed image, checking that it is not empty and the row fits a `u32`.
fn packed_step(width: u32, height: u32, bytes_per_pixel: usize) -> Result<u32, ImageError> {
    if width == 0 || height == 0 {
        return Err(ImageError::Empty { width, height });
    }
    u32::try_from(u64::from(width) * bytes_per_pixel as u64).map_err(|_| ImageError::TooWide {
        width,
        bytes_per_pixel,
    })
}

/// An `rgb8` image (step = 3 x width) from tightly packed R G B bytes.
pub fn rgb8_image(
    header: Header,
    width: u32,
    height: u32,
    data: Vec<u8>,
) -> Result<Image, ImageError> {
    let step = packed_step(width, height, 3)?;
    let expected = expected_len(width, height, 3);
    if data.len() as u64 != expected {
        return Err(ImageError::BufferSize {
            expected,
            actual: data.len(),
        });
    }
    Ok(Image {
        header,
        height,
        width,
        encoding: Encoding::Rgb8.as_ros().to_string(),
        is_bigendian: 0,
        step,
        data,
    })
}

/// The D435's depth range as the sim and the bag fixtures publish it: nearer or farther
/// reads 0 (no return), as the camera's does.
pub const D435_DEPTH_MIN_M: f32 = 0.1;
pub const D435_DEPTH_MAX_M: f32 = 10.0;

/// Metres to a RealSense depth count: millimetres rounded to nearest, 0 (no data) when the
/// value is NaN / infinite, outside `[min_m, max_m]`, or does not fit in 1..=65535 mm.
pub fn depth_m_to_mm(depth_m: f32, min_m: f32, max_m: f32) -> u16 {
    if !depth_m.is_finite() || depth_m < min_m || depth_m > max_m {
        return 0;
    }
    let mm = (f64::from(depth_m) / DEPTH_UNIT_M).round();
    if (1.0..=f64::from(u16::MAX)).contains(&mm) {
        mm as u16
    } else {
        0
    }
}

/// A `16UC1` depth image in millimetres, as realsense-ros publishes
/// `aligned_depth_to_color/image_raw`, from z-depth in metres (row-major, width x height).
///
/// Each pixel goes through [`depth_m_to_mm`]: NaN, infinite and out-of-range values become 0,
/// which is how a RealSense reports "no depth".
pub fn depth_16uc1_mm(
    header: Header,
    width: u32,
    height: u32,
    depth_m: &[f32],
    min_m: f32,
    max_m: f32,
) -> Result<Image, ImageError> {
    let step = packed_step(width, height, 2)?;
    let expected = expected_len(width, height, 1);
    if depth_m.len() as u64 != expected {
        return Err(ImageError::BufferSize {
            expected,
            actual: depth_m.len(),
        });
    }
    let mut data = Vec::with_capacity(depth_m.len() * 2);
    for &d in depth_m {
        data.extend_from_slice(&depth_m_to_mm(d, min_m, max_m).to_le_bytes());
    }
    Ok(Image {
        header,
        height,
        width,
        encoding: Encoding::Depth16UC1.as_ros().to_string(),
        is_bigendian: 0,
        step,
        data,
    })
}

/// Check the layout of an image against its encoding: non-empty, little endian for multi-byte
/// encodings, `step >= width x bytes per pixel`, `data.len() == step x height`.
pub fn check_layout(img: &Image) -> Result<Encoding, ImageError> {
    let encoding = Encoding::from_ros(&img.encoding)?;
    if img.width == 0 || img.height == 0 {
        return Err(ImageError::Empty {
            width: img.width,
            height: img.height,
        });
    }
    let bpp = encoding.bytes_per_pixel();
    // Byte order only means something for multi-byte pixels; cv_bridge ignores it for 8-bit.
    if bpp > 1 && img.is_bigendian != 0 {
        return Err(ImageError::BigEndian {
            encoding: img.encoding.clone(),
            flag: img.is_bigendian,
        });
    }
    if u64::from(img.step) < u64::from(img.width) * bpp as u64 {
        return Err(ImageError::StepTooSmall {
            step: img.step,
            width: img.width,
            bytes_per_pixel: bpp,
        });
    }
    let expected = u64::from(img.step) * u64::from(img.height);
    if img.data.len() as u64 != expected {
        return Err(ImageError::DataSize {
            expected,
            actual: img.data.len(),
        });
    }
    Ok(encoding)
}

/// Decode a received `sensor_msgs/Image` (`rgb8`, `bgr8`, `mono8`, `16UC1` in mm, `32FC1` in m)
/// after checking its layout; padded rows (`step` larger than a row) are handled.
///
/// Colour comes back as RGB, depth as metres with `NaN` for "no data". Unsupported encodings,
/// big-endian multi-byte data, a short `step`, a wrong data size or an empty image give an
/// [`ImageError`], never a panic.
pub fn decode_image(img: &Image) -> Result<DecodedImage, ImageError> {
    let encoding = check_layout(img)?;
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let row_bytes = w * encoding.bytes_per_pixel();
    let rows = img.data.chunks_exact(step).map(|r| &r[..row_bytes]);
    let pixels = match encoding {
        Encoding::Rgb8 | Encoding::Mono8 => {
            let mut out = Vec::with_capacity(row_bytes * h);
            rows.for_each(|r| out.extend_from_slice(r));
            if encoding == Encoding::Rgb8 {
                Pixels::Rgb8(out)
            } else {
                Pixels::Mono8(out)
            }
        }
        Encoding::Bgr8 => {
            let mut out = Vec::with_capacity(row_bytes * h);
            for r in rows {
                for p in r.chunks_exact(3) {
                    out.extend_from_slice(&[p[2], p[1], p[0]]);
                }
            }
            Pixels::Rgb8(out)
        }
        Encoding::Depth16UC1 => {
            let mut out = Vec::with_capacity(w * h);
            for r in rows {
                out.extend(r.chunks_exact(2).map(|b| {
                    let mm = u16::from_le_bytes([b[0], b[1]]);
                    if mm == 0 {
                        f32::NAN
                    } else {
                        (f64::from(mm) / 1000.0) as f32
                    }
                }));
            }
            Pixels::DepthM(out)
        }
        Encoding::Depth32FC1 => {
            let mut out = Vec::with_capacity(w * h);
            for r in rows {
                out.extend(r.chunks_exact(4).map(|b| {
                    let d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                    if d.is_finite() && d > 0.0 {
                        d
                    } else {
                        f32::NAN
                    }
                }));
            }
            Pixels::DepthM(out)
        }
    };
    Ok(DecodedImage {
        width: img.width,
        height: img.height,
        encoding,
        pixels,
    })
}
