//! realsense-ros stream profiles: `rgb_camera.color_profile: 640x480x30`,
//! `depth_module.depth_profile: 640x480x30` (width x height x fps; the wrapper also accepts
//! `,` as the separator).

use std::fmt;

use crate::DriverError;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
}

impl Profile {
    /// Parse `WxHxFPS` (or `W,H,FPS`); `param` names the parameter in the error.
    pub fn parse(param: &'static str, value: &str) -> Result<Profile, DriverError> {
        let err = |message: &str| DriverError::Profile {
            param,
            value: value.to_owned(),
            message: message.to_owned(),
        };
        let parts: Vec<&str> = value.split(['x', 'X', ',']).map(str::trim).collect();
        let [w, h, fps] = parts[..] else {
            return Err(err("expected WIDTHxHEIGHTxFPS, e.g. 640x480x30"));
        };
        let width: u32 = w.parse().map_err(|_| err("width is not a whole number"))?;
        let height: u32 = h.parse().map_err(|_| err("height is not a whole number"))?;
        let fps: f64 = fps.parse().map_err(|_| err("fps is not a number"))?;
        if width == 0 || height == 0 {
            return Err(err("width and height must be positive"));
        }
        if !(fps > 0.0 && fps <= 1000.0) {
            return Err(err("fps must be in (0, 1000]"));
        }
        Ok(Profile { width, height, fps })
    }

    /// Seconds between frames.
    pub fn period(&self) -> f64 {
        1.0 / self.fps
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}x{}", self.width, self.height, self.fps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrapper_syntax() {
        let p = Profile::parse("rgb_camera.color_profile", "640x480x30").unwrap();
        assert_eq!((p.width, p.height, p.fps), (640, 480, 30.0));
        assert_eq!(p.to_string(), "640x480x30");
        let p = Profile::parse("p", "1280,720,15").unwrap();
        assert_eq!((p.width, p.height, p.fps), (1280, 720, 15.0));
        for bad in [
            "640x480",
            "0x480x30",
            "640x480x0",
            "axbxc",
            "",
            "640x480x30x1",
        ] {
            let e = Profile::parse("rgb_camera.color_profile", bad).unwrap_err();
            assert!(e.to_string().contains("rgb_camera.color_profile"), "{e}");
        }
    }
}
