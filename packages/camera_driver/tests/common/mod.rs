//! A small generated image folder with good and bad frames, for the source and the component
//! tests.
#![allow(dead_code)]

use std::path::Path;

use camera::Intrinsics;
use camera_driver::calibration;
use image::{ImageBuffer, Luma, Rgb, RgbImage};

pub const W: u32 = 64;
pub const H: u32 = 48;
pub fn intrinsics() -> Intrinsics {
    Intrinsics::from_fovy(W, H, 42.0)
}

pub fn colour(seed: u8) -> RgbImage {
    RgbImage::from_fn(W, H, |x, y| Rgb([x as u8 * 3, y as u8 * 5, seed]))
}

pub fn depth_mm(x: u32, y: u32) -> u16 {
    if x == 0 { 0 } else { 300 + (x + y) as u16 }
}

pub fn depth(w: u32, h: u32) -> ImageBuffer<Luma<u16>, Vec<u16>> {
    ImageBuffer::from_fn(w, h, |x, y| Luma([depth_mm(x, y)]))
}

/// Five frames: 0 and 4 good, 1 has an 8-bit depth, 2 a depth of another size, 3 an
/// unreadable colour file; and one colour image with no depth (5).
pub fn folder(dir: &Path) {
    std::fs::create_dir_all(dir.join("color")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    for i in 0..6u8 {
        let name = format!("f{i:03}");
        let c = dir.join("color").join(format!("{name}.png"));
        if i == 3 {
            std::fs::write(&c, b"not a png").unwrap();
        } else {
            colour(i).save(&c).unwrap();
        }
        let d = dir.join("depth").join(format!("{name}.png"));
        match i {
            1 => image::GrayImage::from_pixel(W, H, Luma([7]))
                .save(&d)
                .unwrap(),
            2 => depth(W / 2, H / 2).save(&d).unwrap(),
            5 => {}
            _ => depth(W, H).save(&d).unwrap(),
        }
    }
    std::fs::write(
        dir.join("camera_info.yaml"),
        calibration::to_yaml(&intrinsics(), "camera"),
    )
    .unwrap();
}
