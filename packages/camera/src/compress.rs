//! image_transport's `compressed` (JPEG) and `compressedDepth` (PNG) transports, as the ROS 2
//! camera drivers offer them on `<image topic>/compressed` and `<image topic>/compressedDepth`.
//!
//! What the C++ plugins put on the wire, read from ros-perception/image_transport_plugins
//! (ROS 2 branches; the sources were looked up with the code search of this project):
//!
//! * `compressed_image_transport/src/compressed_publisher.cpp`: for JPEG,
//!   `format = encoding + "; jpeg compressed " + target`, where `target` is `bgr8` for colour
//!   encodings and `mono8` for grey ones; `data` is the `cv::imencode(".jpg")` file of the image
//!   converted to `target` (a standard JFIF file: the decoder gives back the colours, BGR or RGB
//!   is only OpenCV's order in memory). The subscriber decodes and, when the prefix is `rgb8`,
//!   converts back to `rgb8`. Default `jpeg_quality` 95.
//! * `compressed_depth_image_transport/include/.../compression_common.hpp`:
//!   `enum compressionFormat { UNDEFINED = -1, INV_DEPTH };` and
//!   `struct ConfigHeader { compressionFormat format; float depthParam[2]; };` - 12 bytes, no
//!   padding, host (little-endian) byte order. There is no `PNG` or `RVL` member: the PNG/RVL
//!   choice travels in the `format` string, and `ConfigHeader::format` is always `INV_DEPTH` (0).
//! * `compressed_depth_image_transport/src/codec.cpp`, `encodeCompressedDepthImage`:
//!   `format = encoding + "; compressedDepth " + {"png" | "rvl"}`; `data` = the ConfigHeader
//!   bytes followed by the compressed picture.
//!   - `16UC1`: pixels greater than `depth_max * 1000` (mm) are set to 0, then the raw u16 image
//!     is PNG-encoded; `depthParam` is not set for this path (zero-initialised `ConfigHeader {}`
//!     in the ROS 1 sources, left uninitialised in the ROS 2 ones). We write `[0.0, 0.0]`.
//!   - `32FC1`: inverse-depth quantisation, `A = q (q + 1)`, `B = 1 - A / depth_max`,
//!     `v = A / d + B` as u16 for `d < depth_max` else 0, `depthParam = [A, B]`.
//!
//!   Publisher defaults (`compressed_depth_publisher.cpp`): `png_level` 9, `depth_max` 10.0 m,
//!   `depth_quantization` 100.0.
//! * `decodeCompressedDepthImage`: the encoding is `format` up to `;`; no `;`, or
//!   `compressedDepth` with no suffix, means PNG; the payload must be longer than the 12-byte
//!   header; 32-bit encodings map `v != 0` to `A / (v - B)` and 0 to NaN; 16-bit ones are the
//!   raw PNG pixels.

use std::io::Cursor;

use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{DynamicImage, ExtendedColorType, ImageEncoder, ImageFormat};
use interfaces::sensor_msgs::msg::{CompressedImage, Image};

use crate::{Encoding, ImageError, Pixels, check_layout, decode_image};

/// image_transport's default `jpeg_quality`.
pub const DEFAULT_JPEG_QUALITY: u8 = 95;

/// Size of compressed_depth_image_transport's `ConfigHeader` (int32 + 2 x float32).
pub const CONFIG_HEADER_LEN: usize = 12;

/// `compressionFormat::INV_DEPTH`, the only value the C++ publisher writes.
pub const INV_DEPTH: i32 = 0;

/// compressed_depth_image_transport's `ConfigHeader`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfigHeader {
    /// `compressionFormat`: always [`INV_DEPTH`] (0) from the C++ publisher.
    pub format: i32,
    /// Inverse-depth quantisation `[A, B]` (32FC1 only; `[0, 0]` for 16UC1).
    pub depth_param: [f32; 2],
}

impl ConfigHeader {
    /// The 12 bytes, little endian.
    pub fn to_bytes(self) -> [u8; CONFIG_HEADER_LEN] {
        let mut b = [0u8; CONFIG_HEADER_LEN];
        b[0..4].copy_from_slice(&self.format.to_le_bytes());
        b[4..8].copy_from_slice(&self.depth_param[0].to_le_bytes());
        b[8..12].copy_from_slice(&self.depth_param[1].to_le_bytes());
        b
    }

    /// Read the header from the start of a `/compressedDepth` payload.
    pub fn from_bytes(b: &[u8]) -> Option<Self> {
        let b: &[u8; CONFIG_HEADER_LEN] = b.get(..CONFIG_HEADER_LEN)?.try_into().ok()?;
        let word = |i: usize| [b[i], b[i + 1], b[i + 2], b[i + 3]];
        Some(ConfigHeader {
            format: i32::from_le_bytes(word(0)),
            depth_param: [f32::from_le_bytes(word(4)), f32::from_le_bytes(word(8))],
        })
    }
}

/// Parameters of the compressedDepth publisher (`<topic>.compressedDepth.*` in ROS 2).
///
/// `Default` is the plugin's defaults except `png_level`: the zlib level changes only how hard
/// the encoder tries, not the format (every level decodes to the same pixels), and level 9
/// costs ~0.26 s per 640x480 frame with the `png` crate on a 2-core machine (release build)
/// against ~5 ms at level 2, for ~10 % more bytes. [`CompressedDepthOptions::plugin_defaults`]
/// has the plugin's 9.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompressedDepthOptions {
    /// `depth_max`, metres: deeper pixels are sent as 0 (no data). Default 10.0.
    pub depth_max_m: f64,
    /// `depth_quantization` (32FC1 inverse-depth coding only). Default 100.0.
    pub depth_quantization: f64,
    /// `png_level`, zlib level 1..=9 (clamped). Default 2 (real time); the plugin's is 9.
    pub png_level: u8,
}

impl CompressedDepthOptions {
    /// compressed_depth_image_transport's own defaults: 10 m, 100, PNG level 9.
    pub fn plugin_defaults() -> Self {
        CompressedDepthOptions {
            png_level: 9,
            ..Self::default()
        }
    }
}

impl Default for CompressedDepthOptions {
    fn default() -> Self {
        CompressedDepthOptions {
            depth_max_m: 10.0,
            depth_quantization: 100.0,
            png_level: 2,
        }
    }
}

/// `<image>/compressed` with JPEG, as image_transport's compressed plugin publishes it:
/// `rgb8` gives `format` `"rgb8; jpeg compressed bgr8"`, `bgr8` `"bgr8; jpeg compressed bgr8"`,
/// `mono8` `"mono8; jpeg compressed mono8"`. `quality` is clamped to 1..=100.
pub fn compressed_jpeg(img: &Image, quality: u8) -> Result<CompressedImage, ImageError> {
    let decoded = decode_image(img)?;
    let quality = quality.clamp(1, 100);
    let mut data = Vec::new();
    let encoder = JpegEncoder::new_with_quality(&mut data, quality);
    let target = match &decoded.pixels {
        Pixels::Rgb8(rgb) => {
            encoder.write_image(rgb, img.width, img.height, ExtendedColorType::Rgb8)?;
            "bgr8"
        }
        Pixels::Mono8(grey) => {
            encoder.write_image(grey, img.width, img.height, ExtendedColorType::L8)?;
            "mono8"
        }
        Pixels::DepthM(_) => {
            return Err(ImageError::UnsupportedEncoding {
                encoding: img.encoding.clone(),
                supported: "rgb8, bgr8, mono8 (JPEG); depth goes to compressedDepth",
            });
        }
    };
    Ok(CompressedImage {
        header: img.header.clone(),
        format: format!("{}; jpeg compressed {target}", img.encoding),
        data,
    })
}

/// Decode a `/compressed` message (JPEG or PNG, as image_transport's compressed subscriber
/// does) into a `sensor_msgs/Image` in the encoding named before `;` (`rgb8`, `bgr8` or
/// `mono8`); with no prefix, colour comes back `bgr8` and grey `mono8`. A `compressedDepth`
/// message is handed to [`decode_compressed_depth`].
pub fn decode_compressed(msg: &CompressedImage) -> Result<Image, ImageError> {
    if msg.format.contains("compressedDepth") {
        return decode_compressed_depth(msg);
    }
    let prefix = msg
        .format
        .split_once(';')
        .map(|(enc, _)| enc.trim())
        .filter(|enc| !enc.is_empty());
    let picture = image::ImageReader::new(Cursor::new(&msg.data))
        .with_guessed_format()
        .map_err(ImageError::Read)?;
    let Some(ImageFormat::Jpeg | ImageFormat::Png) = picture.format() else {
        return Err(ImageError::UnsupportedFormat(msg.format.clone()));
    };
    let picture = picture.decode()?;
    let grey = !picture.color().has_color();
    let target = match prefix {
        Some(enc) => match Encoding::from_ros(enc)? {
            e @ (Encoding::Rgb8 | Encoding::Bgr8 | Encoding::Mono8) => e,
            _ => return Err(ImageError::UnsupportedFormat(msg.format.clone())),
        },
        None if grey => Encoding::Mono8,
        None => Encoding::Bgr8,
    };
    let (width, height) = (picture.width(), picture.height());
    let data = match target {
        Encoding::Mono8 => picture.into_luma8().into_raw(),
        Encoding::Rgb8 => picture.into_rgb8().into_raw(),
        _ => {
            let mut d = picture.into_rgb8().into_raw();
            d.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
            d
        }
    };
    Ok(Image {
        header: msg.header.clone(),
        height,
        width,
        encoding: target.as_ros().to_string(),
        is_bigendian: 0,
        step: row_step(width, target)?,
        data,
    })
}

/// `<depth image>/compressedDepth` exactly as compressed_depth_image_transport publishes a
/// `16UC1` image with PNG (options: [`CompressedDepthOptions::default`]): `format`
/// `"16UC1; compressedDepth png"`,
/// `data` = 12-byte [`ConfigHeader`] (`INV_DEPTH`, `[0, 0]`) + a 16-bit greyscale PNG of the
/// millimetres (pixels beyond 10 m become 0). `32FC1` input is inverse-depth coded as the
/// plugin does.
pub fn compressed_depth_png(img: &Image) -> Result<CompressedImage, ImageError> {
    compressed_depth_png_with(img, &CompressedDepthOptions::default())
}

/// [`compressed_depth_png`] with explicit publisher parameters.
pub fn compressed_depth_png_with(
    img: &Image,
    opts: &CompressedDepthOptions,
) -> Result<CompressedImage, ImageError> {
    let encoding = check_layout(img)?;
    let (w, step) = (img.width as usize, img.step as usize);
    let rows = img.data.chunks_exact(step);
    // PngEncoder takes 16-bit samples in native byte order and writes PNG's big endian.
    let mut native: Vec<u8> = Vec::with_capacity(2 * w * img.height as usize);
    let header = match encoding {
        Encoding::Depth16UC1 => {
            // static_cast<uint16_t>(depth_max * 1000.0f) in the plugin: truncation.
            let max_mm = (opts.depth_max_m * 1000.0) as u16;
            for r in rows {
                for b in r[..2 * w].chunks_exact(2) {
                    let mm = u16::from_le_bytes([b[0], b[1]]);
                    let mm = if mm > max_mm { 0 } else { mm };
                    native.extend_from_slice(&mm.to_ne_bytes());
                }
            }
            ConfigHeader {
                format: INV_DEPTH,
                depth_param: [0.0, 0.0],
            }
        }
        Encoding::Depth32FC1 => {
            let z0 = opts.depth_quantization as f32;
            let depth_max = opts.depth_max_m as f32;
            let a = z0 * (z0 + 1.0);
            let b = 1.0 - a / depth_max;
            for r in rows {
                for c in r[..4 * w].chunks_exact(4) {
                    let d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                    // The plugin codes every d < depth_max (NaN fails the test); d <= 0 would be
                    // undefined behaviour there, so it is "no data" here.
                    let code = if d > 0.0 && d < depth_max {
                        (a / d + b) as u16
                    } else {
                        0
                    };
                    native.extend_from_slice(&code.to_ne_bytes());
                }
            }
            ConfigHeader {
                format: INV_DEPTH,
                depth_param: [a, b],
            }
        }
        _ => {
            return Err(ImageError::UnsupportedEncoding {
                encoding: img.encoding.clone(),
                supported: "16UC1, 32FC1 (compressedDepth)",
            });
        }
    };
    let mut data = Vec::with_capacity(CONFIG_HEADER_LEN + native.len() / 2);
    data.extend_from_slice(&header.to_bytes());
    PngEncoder::new_with_quality(
        &mut data,
        CompressionType::Level(opts.png_level.clamp(1, 9)),
        FilterType::Adaptive,
    )
    .write_image(&native, img.width, img.height, ExtendedColorType::L16)?;
    Ok(CompressedImage {
        header: img.header.clone(),
        format: format!("{}; compressedDepth png", img.encoding),
        data,
    })
}

/// Decode a `/compressedDepth` message as compressed_depth_image_transport's subscriber does:
/// `16UC1` gives the millimetre image back bit for bit, `32FC1` the inverse-depth decoded
/// metres (NaN where the code is 0). RVL payloads and other encodings are refused.
pub fn decode_compressed_depth(msg: &CompressedImage) -> Result<Image, ImageError> {
    let (encoding, compression) = match msg.format.split_once(';') {
        None => (msg.format.trim(), "png"),
        Some((enc, rest)) => {
            let compression = if rest.contains("compressedDepth png") {
                "png"
            } else if rest.contains("compressedDepth rvl") {
                "rvl"
            } else if rest.contains("compressedDepth") && !rest.contains("compressedDepth ") {
                "png"
            } else {
                return Err(ImageError::UnsupportedFormat(msg.format.clone()));
            };
            (enc.trim(), compression)
        }
    };
    if compression != "png" {
        return Err(ImageError::UnsupportedFormat(msg.format.clone()));
    }
    let encoding = Encoding::from_ros(encoding)?;
    if !encoding.is_depth() {
        return Err(ImageError::UnsupportedFormat(msg.format.clone()));
    }
    if msg.data.len() <= CONFIG_HEADER_LEN {
        return Err(ImageError::Truncated(msg.data.len()));
    }
    let header =
        ConfigHeader::from_bytes(&msg.data).ok_or(ImageError::Truncated(msg.data.len()))?;
    let picture =
        image::load_from_memory_with_format(&msg.data[CONFIG_HEADER_LEN..], ImageFormat::Png)?;
    let DynamicImage::ImageLuma16(picture) = picture else {
        return Err(ImageError::PayloadMismatch {
            expected: "16-bit greyscale PNG",
            found: format!("{:?}", picture.color()),
        });
    };
    let (width, height) = picture.dimensions();
    let codes = picture.into_raw();
    let data: Vec<u8> = match encoding {
        Encoding::Depth16UC1 => codes.iter().flat_map(|v| v.to_le_bytes()).collect(),
        _ => {
            let [a, b] = header.depth_param;
            codes
                .iter()
                .flat_map(|&v| {
                    let d = if v == 0 {
                        f32::NAN
                    } else {
                        a / (f32::from(v) - b)
                    };
                    d.to_le_bytes()
                })
                .collect()
        }
    };
    Ok(Image {
        header: msg.header.clone(),
        height,
        width,
        encoding: encoding.as_ros().to_string(),
        is_bigendian: 0,
        step: row_step(width, encoding)?,
        data,
    })
}

fn row_step(width: u32, encoding: Encoding) -> Result<u32, ImageError> {
    let bytes_per_pixel = encoding.bytes_per_pixel();
    u32::try_from(u64::from(width) * bytes_per_pixel as u64).map_err(|_| ImageError::TooWide {
        width,
        bytes_per_pixel,
    })
}
