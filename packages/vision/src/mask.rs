//! Instance masks stored over their bounding box (as StrawberryDetection.msg carries them).

use image::{GrayImage, Luma};

/// A binary mask over the box (x0, y0, width, height) of an image of `image_size`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
    /// Row-major, one byte per pixel of the box, 0 or 1.
    pub data: Vec<u8>,
}

impl Mask {
    pub fn empty() -> Mask {
        Mask {
            x0: 0,
            y0: 0,
            width: 0,
            height: 0,
            data: vec![],
        }
    }

    /// The mask of `pixels` (image coordinates), cut to their bounding box.
    pub fn from_pixels(pixels: &[(u32, u32)]) -> Mask {
        if pixels.is_empty() {
            return Mask::empty();
        }
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        for &(x, y) in pixels {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut data = vec![0u8; (w * h) as usize];
        for &(x, y) in pixels {
            data[((y - y0) * w + (x - x0)) as usize] = 1;
        }
        Mask {
            x0,
            y0,
            width: w,
            height: h,
            data,
        }
    }

    /// From a full-image mask (non-zero = inside).
    pub fn from_image(image: &GrayImage) -> Mask {
        let pixels: Vec<(u32, u32)> = image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0[0] > 0)
            .map(|(x, y, _)| (x, y))
            .collect();
        Mask::from_pixels(&pixels)
    }

    /// From a box-local mono8 buffer (non-zero = inside), as the detection message carries it.
    pub fn from_box(x0: u32, y0: u32, width: u32, height: u32, bytes: &[u8]) -> Option<Mask> {
        (bytes.len() == (width * height) as usize).then(|| Mask {
            x0,
            y0,
            width,
            height,
            data: bytes.iter().map(|&b| (b > 0) as u8).collect(),
        })
    }

    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0
            && y >= self.y0
            && x < self.x0 + self.width
            && y < self.y0 + self.height
            && self.data[((y - self.y0) * self.width + (x - self.x0)) as usize] != 0
    }

    pub fn area(&self) -> u32 {
        self.data.iter().map(|&b| b as u32).sum()
    }

    /// Pixels inside, image coordinates.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        self.data
            .iter()
            .enumerate()
            .filter(|(_, b)| **b != 0)
            .map(|(i, _)| {
                (
                    self.x0 + i as u32 % self.width,
                    self.y0 + i as u32 / self.width,
                )
            })
    }

    /// The tight box (x, y, w, h) of the pixels inside, or None when empty.
    pub fn bbox(&self) -> Option<[u32; 4]> {
        let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
        let mut any = false;
        for (x, y) in self.pixels() {
            any = true;
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        any.then(|| [x0, y0, x1 - x0 + 1, y1 - y0 + 1])
    }

    /// Intersection over union with another mask of the same image.
    pub fn iou(&self, other: &Mask) -> f64 {
        let (a, b) = (self.area(), other.area());
        if a == 0 || b == 0 {
            return 0.0;
        }
        let x0 = self.x0.max(other.x0);
        let y0 = self.y0.max(other.y0);
        let x1 = (self.x0 + self.width).min(other.x0 + other.width);
        let y1 = (self.y0 + self.height).min(other.y0 + other.height);
        let mut inter = 0u32;
        for y in y0..y1.max(y0) {
            for x in x0..x1.max(x0) {
                inter += (self.contains(x, y) && other.contains(x, y)) as u32;
            }
        }
        inter as f64 / (a + b - inter) as f64
    }

    /// The largest 8-connected component (detections can carry specks from the prototypes).
    pub fn largest_component(&self) -> Mask {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut label = vec![0u32; w * h];
        let mut best: (u32, Vec<usize>) = (0, vec![]);
        let mut next = 0;
        for start in 0..w * h {
            if self.data[start] == 0 || label[start] != 0 {
                continue;
            }
            next += 1;
            let mut stack = vec![start];
            let mut members = vec![];
            label[start] = next;
            while let Some(i) = stack.pop() {
                members.push(i);
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                            continue;
                        }
                        let j = ny as usize * w + nx as usize;
                        if self.data[j] != 0 && label[j] == 0 {
                            label[j] = next;
                            stack.push(j);
                        }
                    }
                }
            }
            if members.len() as u32 > best.0 {
                best = (members.len() as u32, members);
            }
        }
        let pixels: Vec<(u32, u32)> = best
            .1
            .iter()
            .map(|&i| (self.x0 + (i % w) as u32, self.y0 + (i / w) as u32))
            .collect();
        Mask::from_pixels(&pixels)
    }

    /// The box-local mask as a mono8 image (255 inside).
    pub fn to_box_image(&self) -> GrayImage {
        GrayImage::from_fn(self.width, self.height, |x, y| {
            Luma([self.data[(y * self.width + x) as usize] * 255])
        })
    }

    /// Outer contour of the largest component, image coordinates.
    pub fn contour(&self) -> Vec<(u32, u32)> {
        if self.area() == 0 {
            return vec![];
        }
        // A one-pixel border so contours touching the box edge close.
        let padded = GrayImage::from_fn(self.width + 2, self.height + 2, |x, y| {
            let inside = x > 0
                && y > 0
                && x <= self.width
                && y <= self.height
                && self.data[((y - 1) * self.width + (x - 1)) as usize] != 0;
            Luma([inside as u8 * 255])
        });
        imageproc::contours::find_contours::<i32>(&padded)
            .into_iter()
            .filter(|c| c.border_type == imageproc::contours::BorderType::Outer)
            .max_by_key(|c| c.points.len())
            .map(|c| {
                c.points
                    .iter()
                    .map(|p| {
                        (
                            (p.x - 1 + self.x0 as i32) as u32,
                            (p.y - 1 + self.y0 as i32) as u32,
                        )
                    })
                    .collect()
            })
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(cx: i64, cy: i64, r: i64) -> Mask {
        let mut px = vec![];
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if (x - cx).pow(2) + (y - cy).pow(2) <= r * r {
                    px.push((x as u32, y as u32));
                }
            }
        }
        Mask::from_pixels(&px)
    }

    #[test]
    fn iou_of_a_mask_with_itself_is_one_and_with_a_disjoint_one_zero() {
        let a = disc(20, 20, 5);
        assert_eq!(a.iou(&a), 1.0);
        assert_eq!(a.iou(&disc(60, 60, 5)), 0.0);
        let shifted = disc(22, 20, 5);
        let iou = a.iou(&shifted);
        assert!(iou > 0.5 && iou < 0.9, "{iou}");
        assert_eq!(a.bbox(), Some([15, 15, 11, 11]));
    }

    #[test]
    fn the_largest_component_drops_specks() {
        let mut px: Vec<(u32, u32)> = disc(20, 20, 6).pixels().collect();
        px.push((40, 40));
        let m = Mask::from_pixels(&px).largest_component();
        assert_eq!(m.area(), disc(20, 20, 6).area());
        assert!(!m.contains(40, 40));
    }

    #[test]
    fn the_contour_runs_on_the_boundary() {
        let m = disc(30, 30, 8);
        let c = m.contour();
        assert!(c.len() > 20);
        assert!(c.iter().all(|&(x, y)| m.contains(x, y)));
        assert!(c.contains(&(22, 30)) && c.contains(&(38, 30)));
    }

    #[test]
    fn box_buffers_of_the_wrong_size_are_refused() {
        assert!(Mask::from_box(0, 0, 3, 3, &[1; 8]).is_none());
        let m = Mask::from_box(5, 5, 2, 2, &[0, 255, 255, 0]).unwrap();
        assert!(m.contains(6, 5) && !m.contains(5, 5));
        assert_eq!(m.area(), 2);
    }
}
