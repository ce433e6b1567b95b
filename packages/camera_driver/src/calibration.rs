//! The intrinsics file: the YAML that ROS's camera_calibration_parsers reads and writes (what
//! `camera_calibration` saves and `camera_info_manager` loads), so a real calibration drops in.
//!
//! ```yaml
//! image_width: 640
//! image_height: 480
//! camera_name: camera
//! camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
//! distortion_model: plumb_bob
//! distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}
//! rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
//! projection_matrix: {rows: 3, cols: 4, data: [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0]}
//! ```
//!
//! `image_width`, `image_height` and `camera_matrix` are required; the rest default to an
//! ideal rectified camera (plumb_bob with zero coefficients, R = I, P = [K | 0]), which is what
//! realsense-ros publishes for its rectified colour stream.

use std::path::Path;

use camera::Intrinsics;
use interfaces::sensor_msgs::msg::CameraInfo;
use interfaces::std_msgs::msg::Header;
use serde::Deserialize;

use crate::DriverError;

#[derive(Debug, Deserialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

#[derive(Debug, Deserialize)]
struct CalibrationFile {
    image_width: u32,
    image_height: u32,
    #[serde(default)]
    #[allow(dead_code)]
    camera_name: Option<String>,
    camera_matrix: Matrix,
    #[serde(default)]
    distortion_model: Option<String>,
    #[serde(default)]
    distortion_coefficients: Option<Matrix>,
    #[serde(default)]
    rectification_matrix: Option<Matrix>,
    #[serde(default)]
    projection_matrix: Option<Matrix>,
}

fn fixed<const N: usize>(
    name: &str,
    m: &Matrix,
    rows: usize,
    cols: usize,
) -> Result<[f64; N], String> {
    if m.rows != rows || m.cols != cols || m.data.len() != N {
        return Err(format!(
            "{name} must be {rows}x{cols} with {N} values, got {}x{} with {}",
            m.rows,
            m.cols,
            m.data.len()
        ));
    }
    if m.data.iter().any(|v| !v.is_finite()) {
        return Err(format!("{name} has a non-finite value"));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&m.data);
    Ok(out)
}

/// Parse an intrinsics YAML into the `CameraInfo` to publish (header left empty).
pub fn parse(text: &str) -> Result<CameraInfo, String> {
    let file: CalibrationFile = serde_yaml::from_str(text).map_err(|e| e.to_string())?;
    let k = fixed::<9>("camera_matrix", &file.camera_matrix, 3, 3)?;
    let mut info = Intrinsics {
        width: file.image_width,
        height: file.image_height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
    }
    .camera_info(Header::default());
    info.k = k;
    if let Some(model) = file.distortion_model {
        info.distortion_model = model;
    }
    if let Some(d) = &file.distortion_coefficients {
        if d.data.iter().any(|v| !v.is_finite()) {
            return Err("distortion_coefficients has a non-finite value".into());
        }
        info.d = d.data.clone();
    }
    if let Some(r) = &file.rectification_matrix {
        info.r = fixed::<9>("rectification_matrix", r, 3, 3)?;
    }
    if let Some(p) = &file.projection_matrix {
        info.p = fixed::<12>("projection_matrix", p, 3, 4)?;
    }
    if Intrinsics::from_camera_info(&info).is_none() {
        return Err("image size is zero or camera_matrix has fx/fy <= 0".into());
    }
    Ok(info)
}

/// Read and parse an intrinsics file.
pub fn load(path: &Path) -> Result<CameraInfo, DriverError> {
    let err = |message: String| DriverError::Intrinsics {
        path: path.to_owned(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    parse(&text).map_err(err)
}

/// The YAML of an ideal camera, in the format [`parse`] reads (and camera_calibration_parsers
/// writes), e.g. to describe a folder exported by the simulator.
pub fn to_yaml(k: &Intrinsics, camera_name: &str) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "image_width: {w}\nimage_height: {h}\ncamera_name: {camera_name}\n\
         camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{k}]\n\
         distortion_model: plumb_bob\n\
         distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n\
         rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
         projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{p}]\n",
        w = k.width,
        h = k.height,
        k = list(&k.k()),
        p = list(&k.p()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_real_calibration_fields() {
        let k = Intrinsics::d435_color_640x480();
        let info = parse(&to_yaml(&k, "camera")).unwrap();
        assert_eq!(Intrinsics::from_camera_info(&info), Some(k));
        assert_eq!(info.distortion_model, "plumb_bob");
        assert_eq!(info.d, vec![0.0; 5]);
        assert_eq!(info.p, k.p());

        // As camera_calibration writes it, with distortion that must travel unchanged.
        let real = "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo\n\
            camera_matrix:\n  rows: 3\n  cols: 3\n  data: [615.1, 0, 320.2, 0, 615.3, 241.7, 0, 0, 1]\n\
            distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.1, -0.2, 0.001, 0.002, 0]\n";
        let info = parse(real).unwrap();
        assert_eq!(info.k[0], 615.1);
        assert_eq!(info.k[5], 241.7);
        assert_eq!(info.d, vec![0.1, -0.2, 0.001, 0.002, 0.0]);
        assert_eq!((info.width, info.height), (640, 480));
    }

    #[test]
    fn bad_files_say_why() {
        for (text, want) in [
            ("image_width: 640\nimage_height: 480\n", "camera_matrix"),
            (
                "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2]}\n",
                "9 values",
            ),
            (
                "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [0, 0, 0, 0, 0, 0, 0, 0, 0]}\n",
                "fx/fy",
            ),
            ("not: [valid", ""),
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.contains(want), "{e:?} should mention {want:?}");
        }
        let e = load(Path::new("/nonexistent/camera_info.yaml")).unwrap_err();
        assert!(
            e.to_string().contains("/nonexistent/camera_info.yaml"),
            "{e}"
        );
    }
}
