//! The row inspector's parameters: every one is live, read at each goal's start (the reach
//! layout is re-planned when the band, the standoff range or `rho` change).

use node_runtime::NodeParams;
use row_inspection::{FruitBand, InspectorConfig, PlanConfig};
use serde::{Deserialize, Serialize};

/// The inspection methods, as Inspect.action numbers them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Pbvs,
    Gbs,
    Ngvs,
    Ngvs3d,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Used when a goal's method is out of range.
    pub method: Method,
    /// The fruit band about the row line: depth min/max (m, + away from the aisle) and the
    /// widest regions' heights above the floor (m).
    pub fruit_depth: Vec<f64>,
    pub fruit_height: Vec<f64>,
    /// Base standoffs from the row line the aisle allows (m).
    pub standoff_range: Vec<f64>,
    pub aisle_margin: f64,
    /// Camera distances of the overview views, first choice first (m).
    pub overview_rhos: Vec<f64>,
    pub rho: f64,
    /// Arm moves at this fraction of the URDF's velocity limits; settle before looking (s).
    pub speed_fraction: f64,
    pub settle_time: f64,
    /// Limits on each wait (s).
    pub observe_timeout: f64,
    pub navigate_timeout: f64,
    pub inspect_timeout: f64,
    /// A berry whose servoing converges this close to a berry read already is that berry (m).
    pub merge_gate: f64,
    /// Where each goal's report goes (a folder per goal beneath); empty: no report.
    pub report_dir: String,
}

impl Default for Params {
    fn default() -> Self {
        let plan = PlanConfig::default();
        let inspector = InspectorConfig::default();
        Params {
            method: Method::Ngvs3d,
            fruit_depth: vec![-0.04, 0.04],
            fruit_height: vec![1.10, 1.32],
            standoff_range: plan.standoff_range.to_vec(),
            aisle_margin: plan.aisle_margin,
            overview_rhos: inspector.overview_rhos,
            rho: inspector.rho,
            speed_fraction: 0.3,
            settle_time: 0.3,
            observe_timeout: 3.0,
            navigate_timeout: 60.0,
            inspect_timeout: 120.0,
            merge_gate: 0.025,
            report_dir: "row_report".into(),
        }
    }
}

impl Params {
    pub fn band(&self) -> FruitBand {
        FruitBand {
            depth_min: self.fruit_depth[0],
            depth_max: self.fruit_depth[1],
            low: self.fruit_height[0],
            high: self.fruit_height[1],
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("fruit_depth", &self.fruit_depth),
            ("fruit_height", &self.fruit_height),
            ("standoff_range", &self.standoff_range),
        ] {
            if v.len() != 2 || !v.iter().all(|x| x.is_finite()) || v[0] > v[1] {
                return Err(format!(
                    "{name} needs [min, max] with min <= max, got {v:?}"
                ));
            }
        }
        self.band().validate().map_err(|e| e.to_string())?;
        if self.overview_rhos.is_empty()
            || self.overview_rhos.iter().any(|r| !(*r > 0.1 && *r < 1.0))
        {
            return Err(format!(
                "overview_rhos needs distances in (0.1, 1) m, got {:?}",
                self.overview_rhos
            ));
        }
        for (name, v) in [
            ("rho", self.rho),
            ("speed_fraction", self.speed_fraction),
            ("observe_timeout", self.observe_timeout),
            ("navigate_timeout", self.navigate_timeout),
            ("inspect_timeout", self.inspect_timeout),
            ("merge_gate", self.merge_gate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        if self.speed_fraction > 1.0 {
            return Err("speed_fraction must be <= 1".into());
        }
        if !(self.settle_time.is_finite() && self.settle_time >= 0.0) {
            return Err("settle_time must be >= 0".into());
        }
        Ok(())
    }

    fn descriptions() -> &'static [(&'static str, &'static str)] {
        &[
            (
                "method",
                "default inspection method: pbvs | gbs | ngvs | ngvs3d",
            ),
            (
                "fruit_depth",
                "fruit depth about the row line, m: [min, max]",
            ),
            (
                "fruit_height",
                "widest regions' height above the floor, m: [min, max]",
            ),
            ("report_dir", "where row reports go; empty: none"),
        ]
    }
}
