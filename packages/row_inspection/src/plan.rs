//! Where the base stops along a row and where the camera looks from each stop, from the arm's
//! reach (the URDF through `kinematics`), not from constants.
//!
//! Frames: `odom` is planar for the base (x, y, yaw); the base faces the row (base_footprint
//! +x toward the fruit) and drives sideways along it, as the omnidirectional Thorvald does in a
//! polytunnel aisle. Along-row positions `t` are metres from the row's start toward its end.

use kinematics::Kinematics;
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use mobile_base::Pose2;

use crate::RowError;

/// Where the fruit hangs relative to the row line: what stops are planned for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FruitBand {
    /// Widest regions' depth about the row line, metres (negative: on the aisle's side).
    pub depth_min: f64,
    pub depth_max: f64,
    /// Heights of the widest regions above the floor (base_footprint z), metres.
    pub low: f64,
    pub high: f64,
}

impl FruitBand {
    pub fn validate(&self) -> Result<(), RowError> {
        let finite = [self.depth_min, self.depth_max, self.low, self.high]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.depth_max < self.depth_min || self.high < self.low {
            return Err(RowError::BadGoal(format!(
                "fruit band {self:?}: needs depth_min <= depth_max and low <= high"
            )));
        }
        Ok(())
    }
}

/// Lateral offsets of the grid the reach is sampled on: 1 cm apart, ±0.8 m (the RV-2AJ on
/// its mount reaches ±0.65 m along the row at most).
const OFFSET_STEP: f64 = 0.01;
const OFFSETS: i32 = 80;

/// For one standoff (base_footprint to the row line) the lateral offsets along the row
/// (base_footprint y) from which the arm faces each sample of the fruit band.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachSets {
    pub standoff: f64,
    /// Offsets, metres; `sets[j][i]`: band sample j is faced from offset `offsets[i]`.
    pub offsets: Vec<f64>,
    pub sets: Vec<Vec<bool>>,
}

impl ReachSets {
    /// The widest stop spacing at which every band sample at every point along the row is
    /// faced from some stop (stops at every multiple of the spacing): for each sample, the
    /// offsets it is faced from must hit every residue modulo the spacing.
    pub fn spacing(&self) -> Option<f64> {
        let n = self.offsets.len();
        (2..=n / 2).rev().find_map(|step| {
            self.sets
                .iter()
                .all(|set| {
                    let mut hit = vec![false; step];
                    for (i, ok) in set.iter().enumerate() {
                        if *ok {
                            hit[i % step] = true;
                        }
                    }
                    hit.iter().all(|h| *h)
                })
                .then_some(step as f64 * OFFSET_STEP)
        })
    }

    /// Offsets from which some sample is faced: what a stop's views must cover.
    pub fn extent(&self) -> Option<ReachWindow> {
        let any: Vec<usize> = (0..self.offsets.len())
            .filter(|i| self.sets.iter().any(|s| s[*i]))
            .collect();
        Some(ReachWindow {
            y_min: self.offsets[*any.first()?],
            y_max: self.offsets[*any.last()?],
        })
    }

    /// Whether band sample `j` at along-stop offset `y` is faced.
    fn faced(&self, j: usize, y: f64) -> bool {
        let i = ((y / OFFSET_STEP).round() as i64 + OFFSETS as i64) as usize;
        i < self.offsets.len() && self.sets[j][i]
    }
}

/// The lateral stretch along the row (base_footprint y, metres) that a stop covers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReachWindow {
    pub y_min: f64,
    pub y_max: f64,
}

impl ReachWindow {
    pub fn width(&self) -> f64 {
        self.y_max - self.y_min
    }

    pub fn contains(&self, y: f64) -> bool {
        (self.y_min..=self.y_max).contains(&y)
    }
}

/// The arm's kinematics seen from the base: facing a fruit point from `rho`, base_footprint.
pub struct Reach<'k> {
    kinematics: &'k Kinematics,
    footprint_to_base_link: Isometry3<f64>,
}

impl<'k> Reach<'k> {
    pub fn new(kinematics: &'k Kinematics) -> Result<Self, RowError> {
        let footprint_to_base_link = kinematics
            .description()
            .fixed_transform("base_footprint", "base_link")?;
        Ok(Reach {
            kinematics,
            footprint_to_base_link,
        })
    }

    /// The arm's waist axis (a vertical line) in base_footprint: x, y.
    pub fn waist_xy(&self) -> [f64; 2] {
        let [x, y] = self.kinematics.geometry().waist_xy;
        let p = self.footprint_to_base_link * Point3::new(x, y, 0.0);
        [p.x, p.y]
    }

    /// Where the berry whose widest region the arm faces at `point` (base_footprint) has its
    /// axis: `radius` behind the surface along the horizontal line from the waist (the way
    /// the camera faces it). Seen from two stops a berry's facing surface points differ by up
    /// to its diameter; its axis does not.
    pub fn berry_axis(&self, point: [f64; 3], radius: f64) -> [f64; 3] {
        let w = self.waist_xy();
        let (dx, dy) = (point[0] - w[0], point[1] - w[1]);
        let n = dx.hypot(dy);
        if n < 1e-9 {
            return point;
        }
        [
            point[0] + radius * dx / n,
            point[1] + radius * dy / n,
            point[2],
        ]
    }

    /// `point` (base_footprint) in base_link, the frame the IK takes.
    pub fn to_base_link(&self, point: [f64; 3]) -> Vector3<f64> {
        (self.footprint_to_base_link.inverse() * Point3::from(point)).coords
    }

    /// Joints that face `point` (base_footprint) from `rho`, if any.
    pub fn facing(&self, point: [f64; 3], rho: f64) -> Option<[f64; 5]> {
        self.kinematics
            .facing(&self.to_base_link(point), rho, None)
            .ok()
    }

    /// The reach sets of `band` with the base `standoff` metres from the row line.
    pub fn sets(&self, band: &FruitBand, standoff: f64, rho: f64) -> Result<ReachSets, RowError> {
        band.validate()?;
        let depths = samples(band.depth_min, band.depth_max, 3);
        let heights = samples(band.low, band.high, 6);
        let offsets: Vec<f64> = (-OFFSETS..=OFFSETS)
            .map(|i| i as f64 * OFFSET_STEP)
            .collect();
        let mut sets = Vec::new();
        for &d in &depths {
            for &z in &heights {
                // Neighbouring offsets have neighbouring solutions: starting from the last
                // one converges at once where a cold start tries a dozen seeds.
                let mut last = None;
                sets.push(
                    offsets
                        .iter()
                        .map(|&y| {
                            let point = self.to_base_link([standoff + d, y, z]);
                            let q = self.kinematics.try_facing(&point, rho, last.as_ref());
                            if q.is_some() {
                                last = q;
                            }
                            q.is_some()
                        })
                        .collect(),
                );
            }
        }
        Ok(ReachSets {
            standoff,
            offsets,
            sets,
        })
    }

    /// The camera distance to view `point` (base_footprint) from: the first of `rhos` from
    /// which the arm faces it (near the arm's waist the camera must come closer or stay back).
    pub fn overview_rho(&self, point: [f64; 3], rhos: &[f64]) -> Option<f64> {
        rhos.iter()
            .copied()
            .find(|rho| self.facing(point, *rho).is_some())
    }

    /// The standoff within `range` (2 cm steps) with the widest stop spacing.
    pub fn best_standoff(
        &self,
        band: &FruitBand,
        range: [f64; 2],
        rho: f64,
    ) -> Result<(ReachSets, f64), RowError> {
        let n = ((range[1] - range[0]) / 0.02).round().max(0.0) as usize;
        let standoffs: Vec<f64> = (0..=n).map(|k| range[0] + 0.02 * k as f64).collect();
        // Each standoff is thousands of IK problems of its own: one thread per core.
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let chunk = standoffs.len().div_ceil(threads).max(1);
        let all: Vec<ReachSets> = std::thread::scope(|scope| {
            let workers: Vec<_> = standoffs
                .chunks(chunk)
                .map(|part| {
                    scope.spawn(move || {
                        part.iter()
                            .map(|&standoff| self.sets(band, standoff, rho))
                            .collect::<Result<Vec<_>, _>>()
                    })
                })
                .collect();
            workers
                .into_iter()
                .map(|w| w.join().expect("a reach worker panicked"))
                .collect::<Result<Vec<Vec<_>>, _>>()
        })?
        .into_iter()
        .flatten()
        .collect();
        let mut best: Option<(ReachSets, f64)> = None;
        for sets in all {
            if let Some(spacing) = sets.spacing()
                && best.as_ref().is_none_or(|b| spacing > b.1 + 1e-9)
            {
                best = Some((sets, spacing));
            }
        }
        best.ok_or_else(|| {
            RowError::Unreachable(format!(
                "from no standoff in {range:?} m does the arm face every part of the fruit band {band:?} from some stop"
            ))
        })
    }
}

fn samples(a: f64, b: f64, n: usize) -> Vec<f64> {
    if (b - a).abs() < 1e-9 {
        return vec![a];
    }
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// A row to inspect: the start and end of its fruit line in `odom` (on the floor, under the
/// berries), which the base drives along at the planned standoff on the aisle's side.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub start: [f64; 2],
    pub end: [f64; 2],
}

impl Row {
    pub fn length(&self) -> f64 {
        (self.end[0] - self.start[0]).hypot(self.end[1] - self.start[1])
    }

    /// Unit direction from start to end.
    pub fn direction(&self) -> [f64; 2] {
        let l = self.length().max(1e-12);
        [
            (self.end[0] - self.start[0]) / l,
            (self.end[1] - self.start[1]) / l,
        ]
    }

    /// The along-row coordinate of an `odom` point.
    pub fn along(&self, p: [f64; 2]) -> f64 {
        let d = self.direction();
        (p[0] - self.start[0]) * d[0] + (p[1] - self.start[1]) * d[1]
    }

    pub fn at(&self, t: f64) -> [f64; 2] {
        let d = self.direction();
        [self.start[0] + d[0] * t, self.start[1] + d[1] * t]
    }
}

/// One stop: the base pose in `odom`, its place along the row and the stretch of the row
/// (along-row metres) its arm reaches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub index: usize,
    pub pose: Pose2,
    pub along: f64,
    pub reach: [f64; 2],
}

/// Plan settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanConfig {
    /// How far beyond the row's ends the base may stand, metres (the aisle's ends).
    pub aisle_margin: f64,
    /// Base standoffs from the row line the aisle allows, metres.
    pub standoff_range: [f64; 2],
    /// Longest row accepted, metres.
    pub max_length: f64,
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            aisle_margin: 0.6,
            // A polytunnel aisle leaves the base's centre 1.1-1.45 m from the fruit line.
            standoff_range: [1.1, 1.44],
            max_length: 200.0,
        }
    }
}

/// The stops and what they cover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopPlan {
    pub stops: Vec<Stop>,
    pub standoff: f64,
    pub spacing: f64,
    /// The base-frame lateral stretch each stop's views cover.
    pub extent: ReachWindow,
    /// Share of (band sample, along-row point) pairs over the row that some stop faces.
    pub coverage: f64,
    /// +1 when base +y points from the row's start to its end, -1 otherwise.
    pub sign: f64,
    pub length: f64,
}

impl StopPlan {
    /// What stop `index` looks at (base-frame lateral window): from half a spacing behind it
    /// (the row's start for the first stop) to as far ahead as the arm reaches, within the
    /// row. Every berry is then seen at or before the first stop that can reach it.
    pub fn survey(&self, index: usize) -> ReachWindow {
        let stop = &self.stops[index];
        let behind = if index == 0 {
            0.0
        } else {
            stop.along - self.spacing / 2.0 - SURVEY_MARGIN
        };
        let from = behind.max(stop.reach[0]).max(-SURVEY_MARGIN);
        let to = stop.reach[1].min(self.length + SURVEY_MARGIN);
        let (a, b) = (from - stop.along, to - stop.along);
        if self.sign > 0.0 {
            ReachWindow { y_min: a, y_max: b }
        } else {
            ReachWindow {
                y_min: -b,
                y_max: -a,
            }
        }
    }
}

/// Overlap of one stop's views with the last one's, metres along the row.
const SURVEY_MARGIN: f64 = 0.05;

/// Stops along `row` for a base heading `yaw` (base +x toward the fruit) at the standoff and
/// spacing of `sets`, every point of the fruit band faced from some stop; stops that add no
/// coverage at the row's ends are left out.
pub fn plan_stops(
    row: &Row,
    yaw: f64,
    sets: &ReachSets,
    spacing: f64,
    config: &PlanConfig,
) -> Result<StopPlan, RowError> {
    let length = row.length();
    if !length.is_finite() || length < 0.01 {
        return Err(RowError::BadGoal(format!(
            "row from {:?} to {:?} has length {length:.3} m: nothing to inspect",
            row.start, row.end
        )));
    }
    if length > config.max_length {
        return Err(RowError::BadGoal(format!(
            "row of {length:.1} m is longer than the {} m accepted",
            config.max_length
        )));
    }
    let extent = sets.extent().ok_or_else(|| {
        RowError::Unreachable("the arm faces no part of the fruit band from this standoff".into())
    })?;
    if !(spacing.is_finite() && spacing >= 0.02) {
        return Err(RowError::Unreachable(format!(
            "stop spacing {spacing} m: too narrow to plan"
        )));
    }
    // Base +y (left) against the row's direction.
    let d = row.direction();
    let left = [-yaw.sin(), yaw.cos()];
    let sign = d[0] * left[0] + d[1] * left[1];
    if sign.abs() < 0.9 {
        return Err(RowError::BadGoal(format!(
            "the base (heading {yaw:.2} rad) does not face the row from {:?} to {:?}: the row must run along the base's sideways axis",
            row.start, row.end
        )));
    }
    let sign = sign.signum();
    // A stop at t reaches along-row points t + [a, b].
    let (a, b) = if sign > 0.0 {
        (extent.y_min, extent.y_max)
    } else {
        (-extent.y_max, -extent.y_min)
    };
    let lo = (-b).max(-config.aisle_margin);
    let hi = (length - a).min(length + config.aisle_margin);
    let mut candidates: Vec<f64> = Vec::new();
    let mut t = lo;
    while t <= hi + 1e-9 {
        candidates.push(t);
        t += spacing;
    }
    if candidates.is_empty() {
        candidates.push((lo + hi) / 2.0);
    }
    let points: Vec<f64> = (0..=(length / 0.01).round() as usize)
        .map(|i| i as f64 * 0.01)
        .collect();
    let covered = |stops: &[f64]| -> usize {
        (0..sets.sets.len())
            .map(|j| {
                points
                    .iter()
                    .filter(|p| stops.iter().any(|t| sets.faced(j, (*p - t) * sign)))
                    .count()
            })
            .sum()
    };
    let full = covered(&candidates);
    // Leave out end stops that add nothing.
    loop {
        if candidates.len() > 1 && covered(&candidates[1..]) == full {
            candidates.remove(0);
        } else if candidates.len() > 1 && covered(&candidates[..candidates.len() - 1]) == full {
            candidates.pop();
        } else {
            break;
        }
    }
    let total = (points.len() * sets.sets.len()).max(1);
    // Forward (base +x, toward the fruit) in odom; the base stands `standoff` before the line.
    let forward = [yaw.cos(), yaw.sin()];
    let stops = candidates
        .iter()
        .enumerate()
        .map(|(index, &t)| {
            let p = row.at(t);
            Stop {
                index,
                pose: Pose2 {
                    x: p[0] - forward[0] * sets.standoff,
                    y: p[1] - forward[1] * sets.standoff,
                    yaw,
                },
                along: t,
                reach: [t + a, t + b],
            }
        })
        .collect();
    Ok(StopPlan {
        stops,
        standoff: sets.standoff,
        spacing,
        extent,
        coverage: full as f64 / total as f64,
        sign,
        length,
    })
}

/// Where the camera looks from a stop to find the berries in reach: fruit-band points
/// (base_footprint) to face from `rho`, spaced so the views tile `window`.
pub fn overview_targets(
    window: &ReachWindow,
    band: &FruitBand,
    standoff: f64,
    rho: f64,
    view_fov: (f64, f64),
) -> Vec<[f64; 3]> {
    let (hfov, vfov) = view_fov;
    let depth = standoff + (band.depth_min + band.depth_max) / 2.0;
    // The view's footprint on the fruit plane, 20 % overlap between neighbours.
    let width = 2.0 * rho * (hfov / 2.0).tan() * 0.8;
    let height = 2.0 * rho * (vfov / 2.0).tan() * 0.8;
    let columns = ((window.width() / width).ceil() as usize).max(1);
    let rows = (((band.high - band.low) / height).ceil() as usize).max(1);
    let mut out = Vec::new();
    for r in 0..rows {
        let z = band.low + (band.high - band.low) * (r as f64 + 0.5) / rows as f64;
        for c in 0..columns {
            let y = window.y_min + window.width() * (c as f64 + 0.5) / columns as f64;
            out.push([depth, y, z]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reach sets of a toy arm: one sample faced from offsets -0.3..0.25.
    fn sets() -> ReachSets {
        let offsets: Vec<f64> = (-OFFSETS..=OFFSETS)
            .map(|i| i as f64 * OFFSET_STEP)
            .collect();
        let set = offsets.iter().map(|y| (-0.3..=0.25).contains(y)).collect();
        ReachSets {
            standoff: 1.2,
            offsets,
            sets: vec![set],
        }
    }

    #[test]
    fn the_spacing_is_the_widest_that_leaves_no_gap() {
        let s = sets();
        assert!((s.spacing().unwrap() - 0.56).abs() < 1e-9);
        // A sample faced from two separate stretches (a dead zone in front of the arm).
        let mut split = s.clone();
        split.sets[0] = s
            .offsets
            .iter()
            .map(|y| (0.1..=0.4).contains(&y.abs()))
            .collect();
        assert!((split.spacing().unwrap() - 0.40).abs() < 1e-9);
    }

    #[test]
    fn stops_cover_the_row_end_to_end() {
        let row = Row {
            start: [1.2, 0.0],
            end: [1.2, 3.0],
        };
        let s = sets();
        let plan = plan_stops(&row, 0.0, &s, 0.5, &PlanConfig::default()).unwrap();
        assert!((plan.coverage - 1.0).abs() < 1e-12, "{}", plan.coverage);
        assert!(plan.stops[0].reach[0] <= 0.0);
        assert!(plan.stops.last().unwrap().reach[1] >= 3.0);
        for pair in plan.stops.windows(2) {
            assert!(pair[1].reach[0] < pair[0].reach[1], "gap between stops");
        }
        // The views tile the row: each stop looks from half a spacing behind it onward.
        let first = plan.survey(0);
        assert!(first.y_min <= -plan.stops[0].along + 1e-9);
        for i in 1..plan.stops.len() {
            let w = plan.survey(i);
            let behind = plan.stops[i].along + w.y_min;
            let last_ahead = plan.stops[i - 1].along + plan.survey(i - 1).y_max;
            assert!(behind <= last_ahead, "stop {i}: a stretch no view covers");
        }
        // The base stands the standoff before the line.
        assert!(plan.stops.iter().all(|s| s.pose.x.abs() < 1e-9));
        // Driving the other way flips the window.
        let back = Row {
            start: [1.2, 3.0],
            end: [1.2, 0.0],
        };
        let plan = plan_stops(&back, 0.0, &s, 0.5, &PlanConfig::default()).unwrap();
        assert!(plan.stops[0].pose.y > 2.5);
        assert!((plan.coverage - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_rows_are_refused_with_a_reason() {
        let s = sets();
        let zero = Row {
            start: [1.0, 1.0],
            end: [1.0, 1.0],
        };
        let e = plan_stops(&zero, 0.0, &s, 0.5, &PlanConfig::default()).unwrap_err();
        assert!(e.to_string().contains("length"), "{e}");
        // A row the base would have to drive forward into.
        let across = Row {
            start: [0.0, 0.0],
            end: [3.0, 0.0],
        };
        let e = plan_stops(&across, 0.0, &s, 0.5, &PlanConfig::default()).unwrap_err();
        assert!(e.to_string().contains("does not face"), "{e}");
        let long = Row {
            start: [0.0, 0.0],
            end: [0.0, 500.0],
        };
        assert!(plan_stops(&long, 0.0, &s, 0.5, &PlanConfig::default()).is_err());
    }

    #[test]
    fn overviews_tile_the_window() {
        let band = FruitBand {
            depth_min: -0.04,
            depth_max: 0.05,
            low: 1.1,
            high: 1.32,
        };
        let window = sets().extent().unwrap();
        let t = overview_targets(&window, &band, 1.2, 0.34, (0.94, 0.73));
        assert!(t.len() >= 2);
        assert!(t.iter().all(|p| window.contains(p[1])));
    }

    /// The reach map's quick answer (warm starts, a stalled descent given up) is the exact
    /// IK's answer, offset by offset.
    #[test]
    fn the_quick_reach_map_agrees_with_the_exact_ik() {
        let kinematics = Kinematics::load_default().unwrap();
        let reach = Reach::new(&kinematics).unwrap();
        for (standoff, z) in [(1.16, 1.1), (1.16, 1.32), (1.3, 1.2)] {
            let band = FruitBand {
                depth_min: 0.04,
                depth_max: 0.04,
                low: z,
                high: z,
            };
            let sets = reach.sets(&band, standoff, 0.28).unwrap();
            let exact: Vec<bool> = sets
                .offsets
                .iter()
                .map(|&y| reach.facing([standoff + 0.04, y, z], 0.28).is_some())
                .collect();
            assert_eq!(sets.sets[0], exact, "standoff {standoff}, height {z}");
            let faced = exact.iter().filter(|&&b| b).count();
            assert!(faced > 0 && faced < exact.len());
        }
    }

    #[test]
    fn the_real_arm_faces_the_row_line_from_its_standoff() {
        let kinematics = Kinematics::load_default().unwrap();
        let reach = Reach::new(&kinematics).unwrap();
        // One depth and one height (a full band is row_eval's work: ~5,000 IK problems).
        let band = FruitBand {
            depth_min: 0.0,
            depth_max: 0.0,
            low: 1.2,
            high: 1.2,
        };
        let sets = reach.sets(&band, 1.2, 0.28).unwrap();
        let spacing = sets.spacing().unwrap();
        let extent = sets.extent().unwrap();
        assert!(spacing >= 0.3, "spacing {spacing}");
        assert!(extent.y_min < -0.2 && extent.y_max > 0.2, "{extent:?}");
        // Out of the arm's reach altogether.
        let far = reach.sets(&band, 2.5, 0.28).unwrap();
        assert_eq!(far.spacing(), None);
        assert_eq!(far.extent(), None);
        // In front of the waist the overview comes closer or stays back.
        let rhos = [0.34, 0.3, 0.38, 0.42, 0.28, 0.46];
        for y in [-0.4, -0.2, 0.0, 0.2, 0.4] {
            assert!(
                reach.overview_rho([1.2, y, 1.2], &rhos).is_some(),
                "offset {y}"
            );
        }
        assert_eq!(reach.overview_rho([2.5, 0.0, 1.2], &rhos), None);
        // The axis lies behind the faced surface, away from the waist.
        let w = reach.waist_xy();
        let p = [1.2, 0.3, 1.2];
        let a = reach.berry_axis(p, 0.015);
        let d = |q: [f64; 3]| (q[0] - w[0]).hypot(q[1] - w[1]);
        assert!((d(a) - d(p) - 0.015).abs() < 1e-12);
        assert_eq!(a[2], p[2]);
    }
}
