//! An image folder as a source. The layout is the simulator exporter's (`sim_export` writes
//! `images/` and `depth/` per split) plus the intrinsics file:
//!
//! ```text
//! <folder>/
//!   color/<name>.png|.jpg|.jpeg   colour (8-bit RGB; RGBA/grey are converted); `images/` also works
//!   depth/<name>.png              depth registered to colour: 16-bit grey PNG, millimetres, 0 = none
//!   camera_info.yaml              intrinsics (crate::calibration), also looked for in the parent
//!                                 folder (a sim_export root holding train/ val/ test/)
//! ```
//!
//! Frames play in file-name order; a frame's depth is the file with the same stem.

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageReader};
use interfaces::sensor_msgs::msg::CameraInfo;

use crate::{DriverError, Frame, FrameError, Source, Streams, calibration};

/// Name of the intrinsics file in a folder.
pub const INTRINSICS_FILE: &str = "camera_info.yaml";

#[derive(Debug)]
pub struct FolderSource {
    root: PathBuf,
    /// Frame stems in play order, with the colour file of each.
    frames: Vec<(String, Option<PathBuf>)>,
    depth_dir: PathBuf,
    info: CameraInfo,
    intrinsics_path: PathBuf,
    streams: Streams,
    fps: f64,
}

fn is_colour_file(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .map(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        .unwrap_or(false)
}

fn list(dir: &Path, keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>, DriverError> {
    let entries = std::fs::read_dir(dir).map_err(|e| DriverError::BadSource {
        path: dir.to_owned(),
        message: e.to_string(),
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && keep(p))
        .collect();
    files.sort();
    Ok(files)
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

impl FolderSource {
    /// Open a folder. `intrinsics` overrides the folder's `camera_info.yaml`; `fps` (the colour
    /// profile's) gives the frames their times.
    pub fn open(
        root: &Path,
        intrinsics: Option<&Path>,
        streams: Streams,
        fps: f64,
    ) -> Result<FolderSource, DriverError> {
        if !root.is_dir() {
            return Err(DriverError::MissingSource(root.to_owned()));
        }
        let bad = |message: String| DriverError::BadSource {
            path: root.to_owned(),
            message,
        };
        let color_dir = ["color", "images"]
            .iter()
            .map(|d| root.join(d))
            .find(|d| d.is_dir());
        let depth_dir = root.join("depth");
        let frames: Vec<(String, Option<PathBuf>)> = if streams.color {
            let dir = color_dir.ok_or_else(|| {
                bad("no color/ (or images/) folder of colour images; see the layout in the camera_driver README".into())
            })?;
            list(&dir, is_colour_file)?
                .into_iter()
                .map(|p| (stem(&p), Some(p)))
                .collect()
        } else {
            if !depth_dir.is_dir() {
                return Err(bad("no depth/ folder of 16-bit depth PNGs".into()));
            }
            list(&depth_dir, |p| {
                p.extension().and_then(|e| e.to_str()) == Some("png")
            })?
            .into_iter()
            .map(|p| (stem(&p), None))
            .collect()
        };
        if frames.is_empty() {
            return Err(bad("no frames (PNG/JPG files) found".into()));
        }
        if streams.depth && !depth_dir.is_dir() {
            return Err(bad(
                "no depth/ folder (depth is enabled: set enable_depth false for colour only)"
                    .into(),
            ));
        }
        let intrinsics_path = match intrinsics {
            Some(p) => p.to_owned(),
            None => {
                let here = root.join(INTRINSICS_FILE);
                let parent = root.parent().map(|p| p.join(INTRINSICS_FILE));
                match (here.is_file(), parent) {
                    (true, _) => here,
                    (false, Some(up)) if up.is_file() => up,
                    _ => {
                        return Err(DriverError::Intrinsics {
                            path: here,
                            message: format!(
                                "missing: no {INTRINSICS_FILE} in the folder or its parent, and no \
                                 `intrinsics` parameter; nothing can be published without camera_info"
                            ),
                        });
                    }
                }
            }
        };
        let info = calibration::load(&intrinsics_path)?;
        Ok(FolderSource {
            root: root.to_owned(),
            frames,
            depth_dir,
            info,
            intrinsics_path,
            streams,
            fps,
        })
    }
}

fn read(path: &Path) -> Result<DynamicImage, FrameError> {
    let unreadable = |message: String| FrameError::Unreadable {
        path: path.to_owned(),
        message,
    };
    ImageReader::open(path)
        .map_err(|e| unreadable(e.to_string()))?
        .with_guessed_format()
        .map_err(|e| unreadable(e.to_string()))?
        .decode()
        .map_err(|e| unreadable(e.to_string()))
}

impl Source for FolderSource {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn describe(&self) -> String {
        format!(
            "image folder {} ({} frames, intrinsics {})",
            self.root.display(),
            self.frames.len(),
            self.intrinsics_path.display()
        )
    }

    fn load(&mut self, index: usize) -> Result<Frame, FrameError> {
        let (name, color_path) = &self.frames[index];
        let mut size = None;
        let rgb = match color_path {
            Some(p) if self.streams.color => {
                let img = read(p)?.into_rgb8();
                size = Some(img.dimensions());
                img.into_raw()
            }
            _ => Vec::new(),
        };
        let depth_mm = if self.streams.depth {
            let path = self.depth_dir.join(format!("{name}.png"));
            if !path.is_file() {
                return Err(FrameError::MissingDepth(path));
            }
            let depth = match read(&path)? {
                DynamicImage::ImageLuma16(d) => d,
                other => {
                    return Err(FrameError::DepthNot16Bit {
                        path,
                        found: format!("{:?}", other.color()),
                    });
                }
            };
            let (dw, dh) = depth.dimensions();
            match size {
                Some((w, h)) if (w, h) != (dw, dh) => {
                    return Err(FrameError::DepthSize {
                        depth_width: dw,
                        depth_height: dh,
                        width: w,
                        height: h,
                    });
                }
                _ => size = Some((dw, dh)),
            }
            depth.into_raw()
        } else {
            Vec::new()
        };
        let (width, height) = size.unwrap_or((0, 0));
        Ok(Frame {
            index,
            name: name.clone(),
            time: index as f64 / self.fps,
            width,
            height,
            rgb,
            depth_mm,
            info: self.info.clone(),
        })
    }
}
