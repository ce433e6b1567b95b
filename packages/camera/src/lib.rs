//! The image side of an emulated Intel RealSense D435, shared by the MuJoCo simulator node and
//! the camera_driver node. Pure: no DDS, only the generated message types of `interfaces`.
//!
//! What it produces is what realsense-ros 4.x publishes under `/camera/camera/...`:
//!
//! * [`Intrinsics`]: pinhole model (REP 103 optical frame), projection / deprojection, and the
//!   `plumb_bob` `camera_info` of an aligned, rectified stream;
//! * [`rgb8_image`] (`color/image_raw`) and [`depth_16uc1_mm`]
//!   (`aligned_depth_to_color/image_raw`, `16UC1` millimetres, 0 = no data), and
//!   [`decode_image`], the checked reverse for every encoding a subscriber may see;
//! * image_transport's `/compressed` ([`compressed_jpeg`], [`decode_compressed`]) and
//!   `/compressedDepth` ([`compressed_depth_png`], [`decode_compressed_depth`]) payloads;
//! * seeded Gaussian noise of thesis Table 5.1 ([`add_color_noise`], [`add_depth_noise`]).

mod compress;
mod error;
mod image_msg;
mod intrinsics;
mod noise;
mod transport;

pub use compress::{
    CONFIG_HEADER_LEN, CompressedDepthOptions, ConfigHeader, DEFAULT_JPEG_QUALITY, INV_DEPTH,
    compressed_depth_png, compressed_depth_png_with, compressed_jpeg, decode_compressed,
    decode_compressed_depth,
};
pub use error::ImageError;
pub use image_msg::{
    D435_DEPTH_MAX_M, D435_DEPTH_MIN_M, DEPTH_UNIT_M, DecodedImage, Encoding, Pixels, check_layout,
    decode_image, depth_16uc1_mm, depth_m_to_mm, rgb8_image,
};
pub use intrinsics::{D435_COLOR_FOVY_DEG, Intrinsics, PLUMB_BOB};
pub use noise::{
    D435_BASELINE_M, D435_DEPTH_FOCAL_PX, DepthNoise, THESIS_COLOR_NOISE_STD,
    THESIS_DEPTH_NOISE_STD, add_color_noise, add_depth_noise,
};
pub use transport::CaptureMerge;
