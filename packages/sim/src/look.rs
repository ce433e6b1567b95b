//! How a world looks: the fixed look every committed model was trained on, or a look drawn
//! from the world's seed (domain randomisation, issue 15): painted berry textures with achenes,
//! ripening gradients and mould lesions, glossy skins, serrated leaflets with veins, foliage
//! behind the fruit, gutter, grow bag, ground, tunnel plastic and the next row in varying
//! colours, sun of varying colour temperature with hard shadows, and distractors (irrigation
//! pipe and drippers, twine, plant labels, truss clips).
//!
//! Every factor has a training range and a disjoint **held-out** range ([`Appearance::Shifted`],
//! the appearance-shifted test set): a model trained on [`Appearance::Randomised`] worlds never
//! saw a shifted world's colours, light or camera. The ranges are [`TRAIN`] and [`SHIFTED`],
//! listed in `packages/sim/docs/appearance.md`.
//!
//! The look is drawn from its own random stream (the world seed mixed with a constant), so a
//! world's geometry (berries, leaves, their classes and poses) is the same under every
//! appearance: one seed gives the same berries in the fixed and in a randomised look.

use std::fmt::Write as _;

use image::RgbImage;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::world::Leaf;

/// Which look a world gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Appearance {
    /// The fixed look (flat-textured berries, ellipsoid leaflets, grey tunnel, white light):
    /// the default world's; every committed model was trained on it.
    #[default]
    Fixed,
    /// Drawn from the training ranges ([`TRAIN`]).
    Randomised,
    /// Drawn from the held-out ranges ([`SHIFTED`]): the appearance-shifted test set.
    Shifted,
}

impl Appearance {
    pub fn is_fixed(&self) -> bool {
        *self == Appearance::Fixed
    }

    pub fn name(self) -> &'static str {
        match self {
            Appearance::Fixed => "fixed",
            Appearance::Randomised => "randomised",
            Appearance::Shifted => "shifted",
        }
    }

    /// The ranges a look of this appearance is drawn from (`None`: the fixed look).
    pub fn ranges(self) -> Option<&'static Ranges> {
        match self {
            Appearance::Fixed => None,
            Appearance::Randomised => Some(&TRAIN),
            Appearance::Shifted => Some(&SHIFTED),
        }
    }
}

impl std::str::FromStr for Appearance {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "fixed" => Ok(Appearance::Fixed),
            "randomised" | "randomized" => Ok(Appearance::Randomised),
            "shifted" => Ok(Appearance::Shifted),
            _ => Err(format!(
                "appearance {s:?}: want fixed, randomised or shifted"
            )),
        }
    }
}

/// A value is drawn uniformly from the union of these intervals (each weighted by its width).
pub type Span = &'static [(f64, f64)];

/// Colours as HSV: hue in degrees (may wrap past 360), saturation and value in [0, 1].
#[derive(Debug, Clone, Copy)]
pub struct HsvRange {
    pub hue: Span,
    pub saturation: Span,
    pub value: Span,
}

/// Every range a look and its camera effects are drawn from.
#[derive(Debug, Clone, Copy)]
pub struct Ranges {
    /// Sun colour temperature, kelvin.
    pub kelvin: Span,
    /// Sun intensity, times the world's `light`.
    pub sun: Span,
    /// Ambient (the headlight), times the fixed look's.
    pub ambient: Span,
    /// Share of worlds with hard shadows.
    pub shadows: f64,
    pub ripe: HsvRange,
    /// Unripe berries: each variant takes one of these stages (green, white, blushing ...).
    pub unripe: &'static [HsvRange],
    /// Share of an affected berry's skin under lesions.
    pub lesion_cover: Span,
    pub achene: HsvRange,
    /// Skin specular and shininess (MuJoCo material, 0–1).
    pub specular: Span,
    pub shininess: Span,
    pub leaf: HsvRange,
    /// Extra leaves behind the fruit, per plant: bands of (at least, at most).
    pub back_leaves: &'static [(u32, u32)],
    /// Gutter, grow bag, tunnel plastic colours: one of these, jittered by ±0.04.
    pub gutter: &'static [[f64; 3]],
    pub bag: &'static [[f64; 3]],
    pub plastic: &'static [[f64; 3]],
    pub ground: &'static [Ground],
    /// Chance the next row stands behind this one, and how far behind (metres).
    pub next_row: f64,
    pub next_row_distance: Span,
    /// Distractor colours (labels, clips); the irrigation pipe is always black.
    pub distractor: &'static [[f64; 3]],
    pub camera: CameraRanges,
}

/// Per-image camera effects' ranges.
#[derive(Debug, Clone, Copy)]
pub struct CameraRanges {
    /// Exposure gain on linear-ish 0–255 values.
    pub exposure: Span,
    /// Per-channel white-balance error, |gain − 1|.
    pub white_balance: Span,
    /// Gaussian blur sigma, pixels (0: none).
    pub blur: Span,
    /// JPEG quality of the compressed colour stream.
    pub jpeg_quality: Span,
    /// Share of depth pixels lost in small holes (beside the holes at depth edges, always).
    pub depth_holes: Span,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ground {
    Soil,
    /// Black woven ground-cover mat.
    Mat,
    Gravel,
    Grass,
    /// Straw mulch between the rows.
    Straw,
    /// A concrete or compacted path.
    Concrete,
}

/// The training ranges. Wherever a held-out band of [`SHIFTED`] can be flanked, training bands
/// lie on both sides of it: a shifted world's values are gaps the model never saw inside the
/// spread it did see, so the shifted set tests generalisation across the ranges rather than
/// extrapolation beyond them (what the first version of these ranges measured: the shifted set
/// read 0.13 mAP). Saturation, value and specular above the held-out bands cannot be flanked.
pub const TRAIN: Ranges = Ranges {
    kelvin: &[(2000.0, 2600.0), (4100.0, 7900.0), (11100.0, 13500.0)],
    sun: &[(0.35, 0.48), (0.72, 1.33), (1.62, 1.85)],
    ambient: &[(0.25, 0.38), (0.67, 1.43), (1.82, 2.1)],
    shadows: 0.6,
    ripe: HsvRange {
        hue: &[(330.0, 339.0), (352.0, 368.0), (377.0, 384.0)],
        saturation: &[(0.5, 0.59), (0.75, 0.95)],
        value: &[(0.3, 0.39), (0.55, 0.9)],
    },
    unripe: &[
        // Green.
        HsvRange {
            hue: &[(70.0, 95.0)],
            saturation: &[(0.35, 0.6)],
            value: &[(0.6, 0.85)],
        },
        // White.
        HsvRange {
            hue: &[(50.0, 70.0)],
            saturation: &[(0.08, 0.2)],
            value: &[(0.85, 0.95)],
        },
        // Yellowish green.
        HsvRange {
            hue: &[(40.0, 54.0)],
            saturation: &[(0.35, 0.5)],
            value: &[(0.7, 0.85)],
        },
        // Blushing, either side of the held-out pink: lilac and salmon tinges.
        HsvRange {
            hue: &[(320.0, 339.0), (356.0, 368.0)],
            saturation: &[(0.12, 0.3)],
            value: &[(0.86, 0.96)],
        },
        // Turning: pink.
        HsvRange {
            hue: &[(350.0, 365.0)],
            saturation: &[(0.32, 0.45)],
            value: &[(0.8, 0.95)],
        },
    ],
    lesion_cover: &[(0.03, 0.09), (0.25, 0.6), (0.81, 0.92)],
    achene: HsvRange {
        hue: &[(2.0, 9.0), (31.0, 69.0), (91.0, 100.0)],
        saturation: &[(0.5, 0.75)],
        value: &[(0.35, 0.49), (0.7, 0.9)],
    },
    specular: &[(0.1, 0.72)],
    shininess: &[(0.0, 0.08), (0.37, 0.95)],
    leaf: HsvRange {
        hue: &[(48.0, 59.0), (85.0, 125.0), (146.0, 160.0)],
        saturation: &[(0.2, 0.29), (0.45, 0.8), (0.91, 1.0)],
        value: &[(0.1, 0.17), (0.25, 0.55), (0.66, 0.75)],
    },
    back_leaves: &[(2, 8), (15, 18)],
    gutter: &[
        [0.1, 0.1, 0.11],
        [0.25, 0.25, 0.26],
        [0.85, 0.85, 0.84],
        [0.05, 0.2, 0.05],
        [0.25, 0.5, 0.25],
        [0.45, 0.47, 0.5],
        [0.75, 0.77, 0.8],
    ],
    bag: &[
        [0.9, 0.9, 0.88],
        [0.12, 0.12, 0.12],
        [0.3, 0.2, 0.12],
        [0.6, 0.45, 0.3],
        [0.55, 0.57, 0.6],
        [0.85, 0.87, 0.9],
    ],
    plastic: &[
        [0.82, 0.85, 0.82],
        [0.9, 0.9, 0.9],
        [0.75, 0.78, 0.78],
        [0.95, 0.9, 0.55],
        [0.8, 0.8, 0.6],
        [0.6, 0.72, 0.95],
        [0.82, 0.9, 1.0],
    ],
    ground: &[Ground::Soil, Ground::Mat, Ground::Straw, Ground::Concrete],
    next_row: 0.6,
    next_row_distance: &[(0.4, 0.55), (1.0, 1.4)],
    // Fruit-coloured ones among them (dark red, salmon, burnt and light orange, magenta), so
    // that a red label is not a berry; the held-out ones lie between.
    distractor: &[
        [0.95, 0.95, 0.92],
        [0.2, 0.6, 0.2],
        [0.95, 0.85, 0.1],
        [0.2, 0.3, 0.8],
        [0.6, 0.0, 0.05],
        [0.95, 0.3, 0.35],
        [0.95, 0.7, 0.35],
        [0.8, 0.35, 0.6],
        [0.7, 0.25, 0.05],
    ],
    camera: CameraRanges {
        exposure: &[(0.45, 0.58), (0.8, 1.26), (1.52, 1.7)],
        white_balance: &[(0.0, 0.075), (0.16, 0.2)],
        blur: &[(0.0, 0.95), (1.65, 2.2)],
        jpeg_quality: &[(25.0, 38.0), (62.0, 95.0)],
        depth_holes: &[(0.0, 0.028), (0.065, 0.09)],
    },
};

/// The held-out ranges: disjoint from [`TRAIN`] wherever a factor is a range or a palette.
pub const SHIFTED: Ranges = Ranges {
    kelvin: &[(2700.0, 4000.0), (8000.0, 11000.0)],
    sun: &[(0.5, 0.7), (1.35, 1.6)],
    ambient: &[(0.4, 0.65), (1.45, 1.8)],
    shadows: 1.0,
    ripe: HsvRange {
        hue: &[(340.0, 351.0), (369.0, 376.0)],
        saturation: &[(0.6, 0.74), (0.96, 1.0)],
        value: &[(0.4, 0.54), (0.91, 1.0)],
    },
    unripe: &[
        // Pale yellow-green.
        HsvRange {
            hue: &[(55.0, 69.0)],
            saturation: &[(0.25, 0.34)],
            value: &[(0.7, 0.84)],
        },
        // Blushing: white with a pink tinge.
        HsvRange {
            hue: &[(340.0, 355.0)],
            saturation: &[(0.12, 0.3)],
            value: &[(0.86, 0.96)],
        },
    ],
    lesion_cover: &[(0.1, 0.24), (0.61, 0.8)],
    achene: HsvRange {
        hue: &[(10.0, 30.0), (70.0, 90.0)],
        saturation: &[(0.5, 0.75)],
        value: &[(0.5, 0.69)],
    },
    specular: &[(0.75, 1.0)],
    shininess: &[(0.1, 0.35)],
    leaf: HsvRange {
        hue: &[(60.0, 84.0), (126.0, 145.0)],
        saturation: &[(0.3, 0.44), (0.81, 0.9)],
        value: &[(0.18, 0.24), (0.56, 0.65)],
    },
    back_leaves: &[(9, 14)],
    gutter: &[[0.15, 0.35, 0.15], [0.6, 0.62, 0.64]],
    bag: &[[0.45, 0.32, 0.2], [0.7, 0.72, 0.75]],
    plastic: &[[0.9, 0.88, 0.7], [0.7, 0.8, 0.92]],
    ground: &[Ground::Gravel, Ground::Grass],
    next_row: 1.0,
    next_row_distance: &[(0.6, 0.95)],
    distractor: &[[0.85, 0.1, 0.1], [0.95, 0.5, 0.1], [0.95, 0.55, 0.7]],
    camera: CameraRanges {
        exposure: &[(0.6, 0.78), (1.28, 1.5)],
        white_balance: &[(0.08, 0.15)],
        blur: &[(1.0, 1.6)],
        jpeg_quality: &[(40.0, 60.0)],
        depth_holes: &[(0.03, 0.06)],
    },
};

fn draw(rng: &mut StdRng, span: Span) -> f64 {
    let total: f64 = span.iter().map(|(a, b)| b - a).sum();
    let mut r = rng.random::<f64>() * total;
    for (a, b) in span {
        if r <= b - a {
            return a + r;
        }
        r -= b - a;
    }
    span.last().map_or(0.0, |s| s.1)
}

fn draw_hsv(rng: &mut StdRng, range: &HsvRange) -> [f64; 3] {
    hsv_to_rgb(
        draw(rng, range.hue),
        draw(rng, range.saturation),
        draw(rng, range.value),
    )
}

fn pick<T: Copy>(rng: &mut StdRng, items: &[T]) -> T {
    items[rng.random_range(0..items.len())]
}

fn jitter(rng: &mut StdRng, rgb: [f64; 3]) -> [f64; 3] {
    rgb.map(|c| (c + rng.random_range(-0.04..0.04)).clamp(0.0, 1.0))
}

/// HSV to RGB, hue in degrees (any).
pub fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h = h.rem_euclid(360.0) / 60.0;
    let c = v * s;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

/// A black body's colour at `kelvin`, its largest channel 1 (Tanner Helland's fit to
/// Mitchell Charity's table; within a few percent from 1,000 to 40,000 K).
pub fn kelvin_to_rgb(kelvin: f64) -> [f64; 3] {
    let t = kelvin / 100.0;
    let r = if t <= 66.0 {
        255.0
    } else {
        329.698_727_446 * (t - 60.0).powf(-0.133_204_759_2)
    };
    let g = if t <= 66.0 {
        99.470_802_586_1 * t.ln() - 161.119_568_166_1
    } else {
        288.122_169_528_3 * (t - 60.0).powf(-0.075_514_849_2)
    };
    let b = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.517_731_223_1 * (t - 10.0).ln() - 305.044_792_730_7
    };
    let rgb = [r, g, b].map(|c: f64| c.clamp(0.0, 255.0));
    let max = rgb.iter().copied().fold(1.0, f64::max);
    rgb.map(|c| c / max)
}

/// One painted skin: what [`paint_berry`] draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Skin {
    /// Colour at the calyx (shoulders) and at the tip: the ripening gradient runs between.
    pub shoulder: [f64; 3],
    pub tip: [f64; 3],
    pub achene: [f64; 3],
    /// Share of the skin under rot and grey mould (affected berries), 0 for sound ones.
    pub lesions: f64,
    /// The lesion noise's level above which the skin is a lesion: its `1 − lesions` quantile.
    pub lesion_threshold: f64,
    pub specular: f64,
    pub shininess: f64,
    pub seed: u32,
}

/// A distractor: something in the scene that is not a berry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Distractor {
    /// A plant label stuck in the grow bag or hung on the gutter: a thin plate.
    Label {
        pos: [f64; 3],
        yaw: f64,
        rgb: [f64; 3],
    },
    /// A truss clip: a small block on the truss where it crosses the gutter's edge.
    Clip { pos: [f64; 3], rgb: [f64; 3] },
    /// Twine hanging from the roof wire to the crown.
    String { x: f64, y: f64 },
}

/// A drawn look.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Look {
    pub appearance: Appearance,
    pub kelvin: f64,
    /// Sun colour × intensity (times the world's `light` where applied).
    pub sun_rgb: [f64; 3],
    pub ambient: f64,
    pub shadows: bool,
    /// Skins by class: ripe, unripe, affected, four variants each.
    pub skins: [Vec<Skin>; 3],
    /// Leaf colour variants (four shades).
    pub leaves: Vec<[f64; 3]>,
    pub leaf_specular: f64,
    /// Extra leaves behind the fruit, hanging over the gutter's aisle face.
    pub back_leaves: Vec<Leaf>,
    pub gutter: [f64; 3],
    pub bag: [f64; 3],
    pub plastic: [f64; 3],
    pub ground: Ground,
    /// How far behind the row the next row stands, metres (`None`: no next row in view).
    pub next_row: Option<f64>,
    /// Whether an irrigation pipe runs along the gutter (with a dripper per plant).
    pub pipe: bool,
    pub distractors: Vec<Distractor>,
    pub seed: u32,
}

/// Skin variants per class.
pub const SKIN_VARIANTS: usize = 4;

/// The look's own random stream of world `seed`: independent of the geometry's.
fn look_rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed ^ 0x6c6f_6f6b_5f72_6e67)
}

impl Look {
    /// The look of world `seed` under `appearance` (`None` for the fixed look). The plants'
    /// `crowns` and the `gutter_height` place the leaves behind the fruit and the distractors.
    pub fn draw(
        seed: u64,
        appearance: Appearance,
        crowns: &[[f64; 3]],
        gutter_height: f64,
    ) -> Option<Look> {
        let ranges = appearance.ranges()?;
        let mut rng = look_rng(seed);
        let kelvin = draw(&mut rng, ranges.kelvin);
        let sun = draw(&mut rng, ranges.sun);
        let sun_rgb = kelvin_to_rgb(kelvin).map(|c| c * sun);
        let ambient = draw(&mut rng, ranges.ambient);
        let shadows = rng.random::<f64>() < ranges.shadows;
        let skin = |rng: &mut StdRng, class: usize| {
            let (shoulder, tip) = match class {
                0 => {
                    let tip = draw_hsv(rng, &ranges.ripe);
                    // Shoulders ripen last: paler and more orange.
                    let pale = rng.random_range(0.1..0.35);
                    let shoulder = [
                        tip[0] + (0.95 - tip[0]) * pale,
                        tip[1] + (0.6 - tip[1]) * pale,
                        tip[2] + (0.3 - tip[2]) * pale,
                    ];
                    (shoulder, tip)
                }
                1 => {
                    let stage = pick(rng, ranges.unripe);
                    let a = draw_hsv(rng, &stage);
                    let b = draw_hsv(rng, &stage);
                    (a, b)
                }
                _ => {
                    // Under the lesions: a dull, darkened ripe or unripe skin.
                    let base = if rng.random::<bool>() {
                        draw_hsv(rng, &ranges.ripe)
                    } else {
                        {
                            let stage = pick(rng, ranges.unripe);
                            draw_hsv(rng, &stage)
                        }
                    };
                    let dull = base.map(|c| c * 0.7 + 0.08);
                    (dull, dull.map(|c| c * 0.9))
                }
            };
            let achene = draw_hsv(rng, &ranges.achene);
            let lesions = if class == 2 {
                draw(rng, ranges.lesion_cover)
            } else {
                0.0
            };
            let specular = draw(rng, ranges.specular);
            let shininess = draw(rng, ranges.shininess);
            let seed: u32 = rng.random();
            Skin {
                shoulder,
                tip,
                achene,
                lesions,
                lesion_threshold: lesion_threshold(seed, lesions),
                specular,
                shininess,
                seed,
            }
        };
        let skins = [0, 1, 2].map(|class| {
            (0..SKIN_VARIANTS)
                .map(|_| skin(&mut rng, class))
                .collect::<Vec<_>>()
        });
        let leaves = (0..4)
            .map(|_| draw_hsv(&mut rng, &ranges.leaf))
            .collect::<Vec<_>>();
        let leaf_specular = rng.random_range(0.05..0.4);
        let mut back_leaves = Vec::new();
        for (plant, c) in crowns.iter().enumerate() {
            // A band is drawn only where there are several, so a one-band look's stream (the
            // held-out one) is what it was when it had a plain (at least, at most).
            let (fewest, most) = match ranges.back_leaves {
                [band] => *band,
                bands => pick(&mut rng, bands),
            };
            for _ in 0..rng.random_range(fewest..=most) {
                back_leaves.push(Leaf {
                    plant: plant as u32,
                    centre: [
                        c[0] + rng.random_range(-0.16..0.16),
                        rng.random_range(-0.085..-0.078),
                        gutter_height - rng.random_range(0.02..0.30),
                    ],
                    // Blades roughly facing the aisle, like the ones hanging in front.
                    quat: crate::world::quat_from_euler(
                        std::f64::consts::FRAC_PI_2 + rng.random_range(-0.4..0.4),
                        rng.random_range(-0.4..0.4),
                        rng.random_range(-0.8..0.8),
                    ),
                    size: rng.random_range(0.025..0.045),
                    shade: rng.random_range(0.0..1.0),
                });
            }
        }
        let gutter = pick(&mut rng, ranges.gutter);
        let gutter = jitter(&mut rng, gutter);
        let bag = pick(&mut rng, ranges.bag);
        let bag = jitter(&mut rng, bag);
        let plastic = pick(&mut rng, ranges.plastic);
        let plastic = jitter(&mut rng, plastic);
        let ground = pick(&mut rng, ranges.ground);
        let next_row = (rng.random::<f64>() < ranges.next_row)
            .then(|| draw(&mut rng, ranges.next_row_distance));
        let pipe = rng.random::<f64>() < 0.7;
        let mut distractors = Vec::new();
        for c in crowns {
            // Labels in the bag's aisle face or hanging from the gutter.
            if rng.random::<f64>() < 0.5 {
                let hang = rng.random::<bool>();
                distractors.push(Distractor::Label {
                    pos: [
                        c[0] + rng.random_range(-0.1..0.1),
                        -0.075,
                        if hang {
                            gutter_height - 0.06
                        } else {
                            gutter_height + 0.1
                        },
                    ],
                    yaw: rng.random_range(-0.3..0.3),
                    rgb: pick(&mut rng, ranges.distractor),
                });
            }
            for _ in 0..rng.random_range(0..3) {
                distractors.push(Distractor::Clip {
                    pos: [
                        c[0] + rng.random_range(-0.12..0.12),
                        -0.078,
                        gutter_height - rng.random_range(0.0..0.03),
                    ],
                    rgb: pick(&mut rng, ranges.distractor),
                });
            }
            if rng.random::<f64>() < 0.35 {
                distractors.push(Distractor::String {
                    x: c[0] + rng.random_range(-0.08..0.08),
                    y: c[1] + rng.random_range(-0.04..0.02),
                });
            }
        }
        Some(Look {
            appearance,
            kelvin,
            sun_rgb,
            ambient,
            shadows,
            skins,
            leaves,
            leaf_specular,
            back_leaves,
            gutter,
            bag,
            plastic,
            ground,
            next_row,
            pipe,
            distractors,
            seed: rng.random(),
        })
    }

    /// The skin material of a berry of `class` (0–2) and id.
    pub fn skin_name(class: usize, id: u32) -> String {
        format!("skin_{class}_{}", id as usize % SKIN_VARIANTS)
    }

    /// MJCF assets of the look: one texture and material per skin and leaf shade, the
    /// ground, the next row's foliage and the sky. The textures are declared flat here and
    /// painted by [`Look::paint`] once the model is compiled (MJCF cannot carry pixels).
    pub fn assets(&self) -> String {
        let mut x = String::new();
        let _ = writeln!(
            x,
            r#"    <texture name="sky" type="skybox" builtin="gradient" rgb1="{:.3} {:.3} {:.3}" rgb2="{:.3} {:.3} {:.3}" width="64" height="64"/>"#,
            self.plastic[0],
            self.plastic[1],
            self.plastic[2],
            self.plastic[0] * 0.7,
            self.plastic[1] * 0.75,
            self.plastic[2] * 0.8
        );
        let _ = writeln!(
            x,
            r#"    <texture name="ground" type="2d" builtin="flat" rgb1="0.3 0.3 0.3" width="{GROUND_SIZE}" height="{GROUND_SIZE}"/>
    <material name="soil" texture="ground" texrepeat="24 24"/>
    <texture name="next_row" type="2d" builtin="flat" rgb1="0.2 0.4 0.2" width="{ROW_SIZE}" height="{ROW_SIZE}"/>
    <material name="next_row" texture="next_row" texrepeat="12 1"/>"#
        );
        let rgba = |c: [f64; 3]| format!("{:.3} {:.3} {:.3} 1", c[0], c[1], c[2]);
        let _ = writeln!(
            x,
            r#"    <material name="gutter" rgba="{}" specular="0.3"/>
    <material name="bag" rgba="{}"/>
    <material name="plastic" rgba="{}"/>
    <material name="metal" rgba="0.55 0.57 0.6 1" specular="0.5"/>
    <material name="pipe" rgba="0.05 0.05 0.05 1" specular="0.4" shininess="0.6"/>
    <material name="twine" rgba="0.85 0.8 0.65 1"/>
    <material name="stem" rgba="0.35 0.5 0.2 1"/>
    <material name="calyx" rgba="0.2 0.45 0.12 1"/>"#,
            rgba(self.gutter),
            rgba(self.bag),
            rgba(self.plastic)
        );
        for (class, skins) in self.skins.iter().enumerate() {
            for (v, skin) in skins.iter().enumerate() {
                let _ = writeln!(
                    x,
                    r#"    <texture name="skin_{class}_{v}" type="2d" builtin="flat" rgb1="1 0 0" width="{SKIN_SIZE}" height="{SKIN_SIZE}"/>
    <material name="skin_{class}_{v}" texture="skin_{class}_{v}" specular="{:.3}" shininess="{:.3}"/>"#,
                    skin.specular, skin.shininess
                );
            }
        }
        for shade in 0..self.leaves.len() {
            let _ = writeln!(
                x,
                r#"    <texture name="leaf_{shade}" type="2d" builtin="flat" rgb1="0 0.5 0" width="{LEAF_SIZE}" height="{LEAF_SIZE}"/>
    <material name="leaf_{shade}" texture="leaf_{shade}" specular="{:.3}"/>"#,
                self.leaf_specular
            );
        }
        x
    }

    /// Paint the declared textures of a compiled model. Textures the model does not have are
    /// skipped (a model without the look's assets has nothing to paint).
    pub fn paint(&self, model: &mut mujoco_rs::prelude::MjModel) {
        for (class, skins) in self.skins.iter().enumerate() {
            for (v, skin) in skins.iter().enumerate() {
                paint_texture(model, &format!("skin_{class}_{v}"), |u, w| {
                    paint_berry(skin, u, w)
                });
            }
        }
        for (shade, rgb) in self.leaves.iter().enumerate() {
            let seed = self.seed.wrapping_add(shade as u32 * 7919);
            paint_texture(model, &format!("leaf_{shade}"), |u, v| {
                paint_leaf(*rgb, seed, u, v)
            });
        }
        let (ground, seed) = (self.ground, self.seed);
        paint_texture(model, "ground", |u, v| paint_ground(ground, seed, u, v));
        let leaf = self.leaves[0];
        paint_texture(model, "next_row", |u, v| {
            paint_foliage(leaf, seed ^ 0x5a5a, u, v)
        });
    }
}

const SKIN_SIZE: u32 = 128;
const LEAF_SIZE: u32 = 128;
const GROUND_SIZE: u32 = 256;
const ROW_SIZE: u32 = 256;

/// Overwrite texture `name`'s pixels with `colour(u, v)` (u, v in [0, 1), v down the image).
fn paint_texture(
    model: &mut mujoco_rs::prelude::MjModel,
    name: &str,
    colour: impl Fn(f64, f64) -> [f64; 3],
) {
    use mujoco_rs::prelude::*;
    let Some(id) = model.name_to_id(MjtObjBase::mjOBJ_TEXTURE, name) else {
        return;
    };
    // SAFETY: the texture's pixels are tex_width × tex_height × tex_nchannel bytes from
    // tex_adr inside tex_data (MuJoCo's layout); nothing else holds the model mutably, and the
    // renderer uploads textures only when its context is made, after this.
    unsafe {
        let m = model.ffi_mut();
        let (w, h) = (
            *m.tex_width.add(id) as usize,
            *m.tex_height.add(id) as usize,
        );
        let channels = *m.tex_nchannel.add(id) as usize;
        let base = m.tex_data.add(*m.tex_adr.add(id) as usize);
        let pixels = std::slice::from_raw_parts_mut(base, w * h * channels);
        for y in 0..h {
            for x in 0..w {
                let c = colour((x as f64 + 0.5) / w as f64, (y as f64 + 0.5) / h as f64);
                let p = &mut pixels[(y * w + x) * channels..][..channels.min(3)];
                for (k, out) in p.iter_mut().enumerate() {
                    *out = (c[k].clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
        }
    }
}

fn hash(x: i64, y: i64, seed: u32) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (seed as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1] at (x, y), lattice spacing 1.
fn value_noise(x: f64, y: f64, seed: u32) -> f64 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let (xi, yi) = (xi as i64, yi as i64);
    let a = hash(xi, yi, seed);
    let b = hash(xi + 1, yi, seed);
    let c = hash(xi, yi + 1, seed);
    let d = hash(xi + 1, yi + 1, seed);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Three octaves of value noise, [0, 1].
fn fbm(x: f64, y: f64, seed: u32) -> f64 {
    (value_noise(x, y, seed) * 0.57
        + value_noise(x * 2.03, y * 2.03, seed + 1) * 0.29
        + value_noise(x * 4.1, y * 4.1, seed + 2) * 0.14)
        .clamp(0.0, 1.0)
}

fn lesion_noise(seed: u32, u: f64, v: f64) -> f64 {
    fbm(u * 5.0, v * 5.0, seed ^ 0xa5)
}

/// The level of [`lesion_noise`] that `cover` of the skin lies above (sampled on a grid).
fn lesion_threshold(seed: u32, cover: f64) -> f64 {
    if cover <= 0.0 {
        return 1.0;
    }
    let mut levels: Vec<f64> = (0..48 * 48)
        .map(|i| lesion_noise(seed, (i % 48) as f64 / 48.0, (i / 48) as f64 / 48.0))
        .collect();
    levels.sort_by(f64::total_cmp);
    let k = ((1.0 - cover) * levels.len() as f64) as usize;
    levels[k.min(levels.len() - 1)]
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

/// A berry's skin at (u around, v from calyx to tip): the ripening gradient, achenes sunk in
/// their pits in staggered rows, and for affected berries brown rot under grey, fuzzy mould.
pub fn paint_berry(skin: &Skin, u: f64, v: f64) -> [f64; 3] {
    let gradient = (v * 1.4 - 0.1).clamp(0.0, 1.0);
    let mottle = fbm(u * 8.0, v * 8.0, skin.seed) - 0.5;
    let mut c = mix(skin.shoulder, skin.tip, gradient).map(|x| x * (1.0 + 0.18 * mottle));
    // Achenes: ~26 around, ~16 rows along, staggered; each a seed in a darker pit.
    let (cols, rows) = (26.0, 16.0);
    let row = (v * rows).floor();
    let shift = if (row as i64) % 2 == 0 { 0.0 } else { 0.5 };
    let cu = ((u * cols + shift).floor() + 0.5 - shift) / cols;
    let cv = (row + 0.5) / rows;
    let jitter_u = (hash(row as i64, (cu * cols) as i64, skin.seed) - 0.5) * 0.3 / cols;
    let du = (u - cu - jitter_u) * cols;
    let dv = (v - cv) * rows;
    let r = (du * du + dv * dv).sqrt();
    if v > 0.04 && v < 0.97 {
        if r < 0.2 {
            c = skin.achene;
        } else if r < 0.36 {
            c = c.map(|x| x * 0.72);
        }
    }
    if skin.lesions > 0.0 {
        let n = lesion_noise(skin.seed, u, v);
        let threshold = skin.lesion_threshold;
        if n > threshold {
            let depth = ((n - threshold) / (1.0 - threshold).max(1e-3) * 2.0).clamp(0.0, 1.0);
            let rot = [0.32, 0.2, 0.12];
            let fuzz = fbm(u * 40.0, v * 40.0, skin.seed ^ 0x5f);
            let mould = [0.62, 0.62, 0.58].map(|x| x * (0.8 + 0.4 * fuzz));
            c = if depth > 0.35 {
                mix(rot, mould, ((depth - 0.35) * 2.5).min(1.0))
            } else {
                mix(c, rot, depth / 0.35)
            };
        }
    }
    c
}

/// A leaflet at (u, v) over its bounding box: the blade's colour with a midrib along u,
/// lateral veins and a mottle.
fn paint_leaf(rgb: [f64; 3], seed: u32, u: f64, v: f64) -> [f64; 3] {
    let mottle = fbm(u * 6.0, v * 6.0, seed) - 0.5;
    let mut c = rgb.map(|x| x * (1.0 + 0.3 * mottle));
    let across = (v - 0.5).abs();
    let vein = |d: f64, w: f64| (1.0 - d / w).max(0.0);
    let midrib = vein(across, 0.02);
    let lateral_phase = (u * 9.0 - across * 6.0).rem_euclid(1.0);
    let lateral = vein((lateral_phase - 0.5).abs(), 0.06) * (across > 0.03) as u8 as f64;
    let lighten = (midrib + 0.6 * lateral).min(1.0);
    c = mix(c, rgb.map(|x| (x * 1.5 + 0.08).min(1.0)), lighten * 0.8);
    c
}

fn paint_ground(ground: Ground, seed: u32, u: f64, v: f64) -> [f64; 3] {
    let n = fbm(u * 16.0, v * 16.0, seed);
    match ground {
        Ground::Soil => [0.36, 0.28, 0.2].map(|x| x * (0.7 + 0.6 * n)),
        Ground::Mat => {
            // A tight weave: alternating over/under strands.
            let (a, b) = ((u * 64.0).fract(), (v * 64.0).fract());
            let over = ((u * 64.0) as i64 + (v * 64.0) as i64) % 2 == 0;
            let strand = if over { a } else { b };
            let shade = 0.08 + 0.06 * (strand * std::f64::consts::PI).sin() + 0.03 * n;
            [shade, shade, shade * 1.05]
        }
        Ground::Gravel => {
            let stones = fbm(u * 48.0, v * 48.0, seed ^ 0x77);
            [0.55, 0.54, 0.5].map(|x| x * (0.55 + 0.7 * stones))
        }
        Ground::Grass => {
            let blades = fbm(u * 80.0, v * 12.0, seed ^ 0x33);
            [0.2, 0.42, 0.12].map(|x| x * (0.6 + 0.8 * blades))
        }
        Ground::Straw => {
            // Long stalks lying every which way: two crossed streak directions.
            let along = fbm(u * 90.0, v * 8.0, seed ^ 0x51);
            let across = fbm(u * 8.0, v * 90.0, seed ^ 0x52);
            let stalk = along.max(across);
            [0.78, 0.66, 0.38].map(|x| x * (0.45 + 0.75 * stalk))
        }
        Ground::Concrete => [0.62, 0.61, 0.58].map(|x| x * (0.85 + 0.25 * n)),
    }
}

/// Dense foliage seen from afar (the next row): leaf-sized blobs of light and shade.
fn paint_foliage(rgb: [f64; 3], seed: u32, u: f64, v: f64) -> [f64; 3] {
    let leaves = fbm(u * 24.0, v * 24.0, seed);
    let gaps = fbm(u * 6.0, v * 6.0, seed ^ 0x11);
    if gaps < 0.3 {
        return [0.08, 0.08, 0.07];
    }
    rgb.map(|x| x * (0.5 + 0.9 * leaves))
}

/// A leaflet's outline in its unit box (x along the blade from the petiole, −1 to 1; y across,
/// −1 to 1): an ellipse with `TEETH` serrations, extruded by `thickness` metres. Returns MJCF
/// mesh attributes with texture coordinates (u along, v across), both faces wound outwards.
pub fn serrated_leaflet_mesh(thickness: f64) -> String {
    const TEETH: usize = 22;
    const STEPS: usize = TEETH * 2;
    let mut outline = Vec::with_capacity(STEPS);
    for k in 0..STEPS {
        let a = k as f64 / STEPS as f64 * std::f64::consts::TAU;
        // Every other point is a tooth's tip; teeth fade out towards the petiole (x = -1).
        let tooth = if k % 2 == 0 { 1.0 } else { 0.9 };
        let near_petiole = (a.cos() + 1.0) / 2.0;
        let r = 1.0 - (1.0 - tooth) * (0.3 + 0.7 * near_petiole);
        outline.push([r * a.cos(), r * a.sin()]);
    }
    let mut vertex = String::new();
    let mut texcoord = String::new();
    let half = thickness / 2.0;
    // 0: top centre, 1: bottom centre, then the rim: top ring 2.., bottom ring 2 + STEPS..
    for z in [half, -half] {
        let _ = write!(vertex, "0 0 {z:.5} ");
        let _ = write!(texcoord, "0.5 0.5 ");
    }
    for z in [half, -half] {
        for p in &outline {
            let _ = write!(vertex, "{:.4} {:.4} {z:.5} ", p[0], p[1]);
            let _ = write!(
                texcoord,
                "{:.4} {:.4} ",
                (p[0] + 1.0) / 2.0,
                (p[1] + 1.0) / 2.0
            );
        }
    }
    let mut face = String::new();
    let top = |k: usize| 2 + k % STEPS;
    let bottom = |k: usize| 2 + STEPS + k % STEPS;
    for k in 0..STEPS {
        let _ = write!(face, "0 {} {} ", top(k), top(k + 1));
        let _ = write!(face, "1 {} {} ", bottom(k + 1), bottom(k));
        let _ = write!(
            face,
            "{} {} {} {} {} {} ",
            top(k),
            bottom(k),
            bottom(k + 1),
            top(k),
            bottom(k + 1),
            top(k + 1)
        );
    }
    format!(
        r#"vertex="{}" texcoord="{}" face="{}""#,
        vertex.trim(),
        texcoord.trim(),
        face.trim()
    )
}

/// Per-image camera effects: what a real colour and depth stream does to a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraEffects {
    pub exposure: f64,
    /// Per-channel gains (white balance).
    pub white_balance: [f64; 3],
    pub blur: f64,
    pub jpeg_quality: u8,
    pub depth_holes: f64,
    pub seed: u64,
}

impl CameraEffects {
    /// Effects drawn from `appearance`'s camera ranges (`None` for the fixed look).
    pub fn draw(rng: &mut StdRng, appearance: Appearance) -> Option<CameraEffects> {
        let r = appearance.ranges()?.camera;
        let exposure = draw(rng, r.exposure);
        let white_balance = [0; 3].map(|_| {
            let e = draw(rng, r.white_balance);
            if rng.random::<bool>() {
                1.0 + e
            } else {
                1.0 - e
            }
        });
        Some(CameraEffects {
            exposure,
            white_balance,
            blur: draw(rng, r.blur),
            jpeg_quality: draw(rng, r.jpeg_quality).round() as u8,
            depth_holes: draw(rng, r.depth_holes),
            seed: rng.random(),
        })
    }

    /// Both effects on one frame, in place (`depth` row-major at the image's width).
    pub fn apply(&self, rgb: &mut RgbImage, depth: &mut [f32]) -> Result<(), image::ImageError> {
        self.apply_color(rgb)?;
        self.apply_depth(depth, rgb.width() as usize);
        Ok(())
    }

    /// Exposure and white balance, blur, then a JPEG round trip, in place.
    pub fn apply_color(&self, rgb: &mut RgbImage) -> Result<(), image::ImageError> {
        for p in rgb.pixels_mut() {
            for k in 0..3 {
                let v = p.0[k] as f64 * self.exposure * self.white_balance[k];
                p.0[k] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        if self.blur > 0.05 {
            *rgb = imageproc::filter::gaussian_blur_f32(rgb, self.blur as f32);
        }
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, self.jpeg_quality)
            .encode_image(&*rgb)?;
        *rgb = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)?.to_rgb8();
        Ok(())
    }

    /// The D435's depth: the thesis's noise, no depth (0) at depth edges (where the IR
    /// projector's shadow falls, on the far side of an edge) and in small random holes.
    pub fn apply_depth(&self, depth: &mut [f32], width: usize) {
        let mut rng = StdRng::seed_from_u64(self.seed);
        camera::add_depth_noise(depth, &camera::DepthNoise::thesis_d435(), &mut rng);
        let height = depth.len() / width.max(1);
        let original = depth.to_vec();
        for y in 0..height {
            for x in 1..width {
                let (a, b) = (original[y * width + x - 1], original[y * width + x]);
                // The far side of a jump of more than 3 cm loses a few pixels.
                if a.is_finite() && b.is_finite() && (a - b).abs() > 0.03 {
                    let far = if a > b { x - 1 } else { x };
                    let lo = far.saturating_sub(1);
                    for xx in lo..=(far + 1).min(width - 1) {
                        depth[y * width + xx] = 0.0;
                    }
                }
            }
        }
        let holes = (self.depth_holes * depth.len() as f64 / 30.0) as usize;
        for _ in 0..holes {
            let (cx, cy) = (rng.random_range(0..width), rng.random_range(0..height));
            let r = rng.random_range(1..5) as i64;
            for dy in -r..=r {
                for dx in -r..=r {
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if dx * dx + dy * dy <= r * r
                        && (0..width as i64).contains(&x)
                        && (0..height as i64).contains(&y)
                    {
                        depth[y as usize * width + x as usize] = 0.0;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every factor drawn from spans: its name, training and held-out spans, and whether the
    /// held-out bands are flanked by training ones (not where they reach the top of the scale).
    fn factor_spans() -> Vec<(&'static str, Span, Span, bool)> {
        let (t, s) = (&TRAIN, &SHIFTED);
        vec![
            ("kelvin", t.kelvin, s.kelvin, true),
            ("sun", t.sun, s.sun, true),
            ("ambient", t.ambient, s.ambient, true),
            ("ripe hue", t.ripe.hue, s.ripe.hue, true),
            (
                "ripe saturation",
                t.ripe.saturation,
                s.ripe.saturation,
                false,
            ),
            ("ripe value", t.ripe.value, s.ripe.value, false),
            ("lesions", t.lesion_cover, s.lesion_cover, true),
            ("achene hue", t.achene.hue, s.achene.hue, true),
            ("achene value", t.achene.value, s.achene.value, true),
            ("specular", t.specular, s.specular, false),
            ("shininess", t.shininess, s.shininess, true),
            ("leaf hue", t.leaf.hue, s.leaf.hue, true),
            (
                "leaf saturation",
                t.leaf.saturation,
                s.leaf.saturation,
                true,
            ),
            ("leaf value", t.leaf.value, s.leaf.value, true),
            ("next row", t.next_row_distance, s.next_row_distance, true),
            ("exposure", t.camera.exposure, s.camera.exposure, true),
            (
                "white balance",
                t.camera.white_balance,
                s.camera.white_balance,
                true,
            ),
            ("blur", t.camera.blur, s.camera.blur, true),
            ("jpeg", t.camera.jpeg_quality, s.camera.jpeg_quality, true),
            ("holes", t.camera.depth_holes, s.camera.depth_holes, true),
        ]
    }

    #[test]
    fn training_and_held_out_ranges_do_not_overlap() {
        let overlap = |a: Span, b: Span| {
            a.iter()
                .any(|(a0, a1)| b.iter().any(|(b0, b1)| a0 < b1 && b0 < a1))
        };
        let (t, s) = (&TRAIN, &SHIFTED);
        for (name, a, b, _) in factor_spans() {
            assert!(!overlap(a, b), "{name}: {a:?} overlaps {b:?}");
        }
        for (name, train, shifted) in [
            ("gutter", t.gutter, s.gutter),
            ("bag", t.bag, s.bag),
            ("plastic", t.plastic, s.plastic),
            ("distractor", t.distractor, s.distractor),
        ] {
            for c in shifted {
                // Colours are jittered by ±0.04: apart by more than twice that on some channel.
                let near = train
                    .iter()
                    .any(|q| (0..3).all(|i| (q[i] - c[i]).abs() < 0.09));
                assert!(!near, "{name} {c:?} is in the training palette {train:?}");
            }
        }
        assert!(s.ground.iter().all(|g| !t.ground.contains(g)));
        // An unripe stage is a box in HSV: a held-out one is apart from every training one
        // along some axis.
        for held_out in s.unripe {
            for seen in t.unripe {
                assert!(
                    !overlap(held_out.hue, seen.hue)
                        || !overlap(held_out.saturation, seen.saturation)
                        || !overlap(held_out.value, seen.value),
                    "unripe stage {held_out:?} overlaps {seen:?}"
                );
            }
        }
        for &(a0, a1) in s.back_leaves {
            assert!(t.back_leaves.iter().all(|&(b0, b1)| a1 < b0 || b1 < a0));
        }
    }

    #[test]
    fn held_out_bands_lie_inside_the_training_spread_where_they_can() {
        // Training values on both sides of every held-out band that can be flanked: the
        // shifted set then tests what lies between seen values, not beyond them.
        let flanked = |train: Span, held_out: Span| {
            held_out.iter().all(|(h0, h1)| {
                train.iter().any(|(_, t1)| t1 < h0) && train.iter().any(|(t0, _)| t0 > h1)
            })
        };
        for (name, a, b, _) in factor_spans().into_iter().filter(|f| f.3) {
            assert!(flanked(a, b), "{name}: {b:?} is not inside {a:?}");
        }
    }

    #[test]
    fn draws_stay_in_their_spans() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..1000 {
            let v = draw(&mut rng, SHIFTED.kelvin);
            assert!((2700.0..=4000.0).contains(&v) || (8000.0..=11000.0).contains(&v));
        }
    }

    #[test]
    fn colour_temperature_runs_from_warm_to_cold() {
        let warm = kelvin_to_rgb(3000.0);
        let white = kelvin_to_rgb(6600.0);
        let cold = kelvin_to_rgb(10000.0);
        assert!(warm[0] > warm[2] * 1.5, "{warm:?}");
        assert!(cold[2] > cold[0], "{cold:?}");
        assert!(white.iter().all(|c| *c > 0.95), "{white:?}");
    }

    #[test]
    fn looks_repeat_by_seed_and_differ_between_seeds() {
        let crowns = [[0.0, 0.05, 1.47], [0.3, 0.05, 1.47]];
        let a = Look::draw(5, Appearance::Randomised, &crowns, 1.35).unwrap();
        let b = Look::draw(5, Appearance::Randomised, &crowns, 1.35).unwrap();
        let c = Look::draw(6, Appearance::Randomised, &crowns, 1.35).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(Look::draw(5, Appearance::Fixed, &crowns, 1.35).is_none());
    }

    #[test]
    fn affected_skins_carry_lesions_and_sound_ones_achenes() {
        let crowns = [[0.0, 0.05, 1.47]];
        let look = Look::draw(9, Appearance::Randomised, &crowns, 1.35).unwrap();
        let grid = |skin: &Skin| {
            (0..64)
                .flat_map(|y| (0..64).map(move |x| (x as f64 / 64.0, y as f64 / 64.0)))
                .map(|(u, v)| paint_berry(skin, u, v))
                .collect::<Vec<_>>()
        };
        let grey = |c: &[f64; 3]| {
            let max = c.iter().copied().fold(0.0, f64::max);
            let min = c.iter().copied().fold(1.0, f64::min);
            max > 0.35 && max - min < 0.08
        };
        for skin in &look.skins[2] {
            let pixels = grid(skin);
            let mould = pixels.iter().filter(|c| grey(c)).count() as f64 / 4096.0;
            let lesions = (0..4096)
                .filter(|i| {
                    let (u, v) = ((i % 64) as f64 / 64.0, (i / 64) as f64 / 64.0);
                    lesion_noise(skin.seed, u, v) > skin.lesion_threshold
                })
                .count() as f64
                / 4096.0;
            assert!(mould > 0.02, "affected skin with {mould} mould");
            assert!(
                (lesions - skin.lesions).abs() < 0.05,
                "{lesions} of the skin under lesions, drawn {}",
                skin.lesions
            );
        }
        for skin in &look.skins[0] {
            let pixels = grid(skin);
            let achenes = pixels.iter().filter(|c| **c == skin.achene).count();
            assert!(achenes > 40, "{achenes} achene pixels");
            assert!(!pixels.iter().any(grey));
        }
    }

    #[test]
    fn the_leaflet_mesh_is_closed() {
        let mesh = serrated_leaflet_mesh(0.0015);
        let faces: Vec<usize> = mesh
            .split("face=\"")
            .nth(1)
            .unwrap()
            .trim_end_matches('"')
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        // Every edge of a closed surface is used once in each direction.
        let mut edges = std::collections::BTreeMap::<(usize, usize), i32>::new();
        for t in faces.chunks(3) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
            }
        }
        assert!(edges.values().all(|v| *v == 0));
    }

    #[test]
    fn camera_effects_change_the_frame_and_repeat_by_seed() {
        let mut rng = StdRng::seed_from_u64(1);
        let fx = CameraEffects::draw(&mut rng, Appearance::Shifted).unwrap();
        let frame = RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([(x * 4) as u8, (y * 5) as u8, 90])
        });
        let (mut a, mut b) = (frame.clone(), frame.clone());
        fx.apply_color(&mut a).unwrap();
        fx.apply_color(&mut b).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, frame);
        let mut depth = vec![0.25f32; 64 * 48];
        for y in 0..48 {
            for x in 32..64 {
                depth[y * 64 + x] = 0.6;
            }
        }
        fx.apply_depth(&mut depth, 64);
        // Holes at the edge, on its far side.
        assert!((0..48).all(|y| depth[y * 64 + 32] == 0.0));
        assert!(depth.iter().filter(|d| **d > 0.0).count() > 64 * 48 / 2);
    }
}
