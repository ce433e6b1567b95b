//! The servo's parameters: which are live (every one but the model and the image copies)
//! and how they map onto the servoing crate's configurations.

use node_runtime::NodeParams;
use serde::{Deserialize, Serialize};
use servoing::{
    AccuracyModel, GbsConfig, NgvsConfig, NgvsSelection, OnnxAccuracyModel, PbvsConfig,
};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// The accuracy model (ONNX); empty = none (GBS / NGVS goals are then refused).
    pub model_path: String,
    /// PBVS: camera-to-berry distance ρ, convergence tolerance, steps, tracking gate.
    pub rho: f64,
    pub pbvs_tolerance: f64,
    pub max_pbvs_steps: i64,
    pub track_gate: f64,
    /// NGVS: gradient threshold and iterations.
    pub gradient_threshold: f64,
    pub max_iterations: i64,
    /// NGVS end pose: "own" (the thesis's rule: each pose's own prediction), "consensus"
    /// (mean prediction of every image on the way) or "confident" (the ensemble heads'
    /// lower confidence bound of the gain over the PBVS pose).
    pub ngvs_selection: NgvsSelection,
    /// GBS moves only when its best displacement beats staying by this predicted margin
    /// (-1: always move, as the thesis).
    pub gbs_min_gain: f64,
    /// Half range of GBS's in-plane grid along both optical axes, metres (thesis: ±3.2 ×
    /// ±3.9 cm; the default is where the accuracy model's data lie).
    pub gbs_half_range: f64,
    /// Uncertainty gates (0: off; a model without heads has none): GBS ranks and moves by
    /// the gain minus this many of the heads' standard deviations; NGVS steps only when the
    /// heads agree by this margin that the step gains.
    pub gbs_confidence: f64,
    pub ngvs_confidence: f64,
    /// 3D GBS: this many distances over ±gbs_half_distance metres along the view axis (1 and
    /// 0: the thesis's plane); more than one needs a distance-aware model.
    pub gbs_distance_steps: i64,
    pub gbs_half_distance: f64,
    /// Seconds to let the arm settle before observing or reading the spectrometer.
    pub settle_time: f64,
    /// A fresh widest-region message must come within this after a move, s.
    pub observe_timeout: f64,
    /// Slowest joint's speed for point-to-point moves, as a fraction of its URDF limit.
    pub speed_fraction: f64,
    /// Longest a single arm move may take, s.
    pub move_timeout: f64,
    /// Also take the colour and depth images' image_transport copies (`/compressed`,
    /// `/compressedDepth`) for captures whose raw frame was lost on the network.
    pub compressed_fallback: bool,
}

impl Default for Params {
    fn default() -> Self {
        let p = PbvsConfig::default();
        let n = NgvsConfig::default();
        Params {
            model_path: String::new(),
            rho: p.rho,
            pbvs_tolerance: p.tolerance,
            max_pbvs_steps: p.max_steps as i64,
            track_gate: p.gate,
            gradient_threshold: n.threshold,
            max_iterations: n.max_iterations as i64,
            ngvs_selection: NgvsSelection::Own,
            // The GBS grid and margin, 3D GBS, chosen on servo_eval's validation worlds
            // (packages/servoing/docs/README.md): past ±0.6 cm the model extrapolates and
            // every move it made went to the grid's edge.
            gbs_min_gain: 0.05,
            gbs_half_range: 0.006,
            gbs_confidence: GbsConfig::default().confidence,
            ngvs_confidence: n.confidence,
            gbs_distance_steps: 5,
            gbs_half_distance: 0.015,
            settle_time: 0.3,
            observe_timeout: 3.0,
            speed_fraction: 0.3,
            move_timeout: 20.0,
            compressed_fallback: true,
        }
    }
}

impl NodeParams for Params {
    fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("rho", self.rho),
            ("pbvs_tolerance", self.pbvs_tolerance),
            ("track_gate", self.track_gate),
            ("observe_timeout", self.observe_timeout),
            ("speed_fraction", self.speed_fraction),
            ("move_timeout", self.move_timeout),
            ("gbs_half_range", self.gbs_half_range),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{name} must be a finite number > 0, got {v}"));
            }
        }
        if self.speed_fraction > 1.0 {
            return Err("speed_fraction must be <= 1".into());
        }
        if self.gbs_distance_steps < 1 {
            return Err("gbs_distance_steps must be >= 1".into());
        }
        if self.max_pbvs_steps < 1 || self.max_iterations < 1 {
            return Err("max_pbvs_steps and max_iterations must be >= 1".into());
        }
        if !self.settle_time.is_finite() || self.settle_time < 0.0 {
            return Err("settle_time must be >= 0".into());
        }
        self.gbs_config().validate().map_err(|e| e.to_string())?;
        self.ngvs_config(false)
            .validate()
            .map_err(|e| e.to_string())?;
        Ok(())
    }

    fn read_only() -> &'static [&'static str] {
        &["model_path", "compressed_fallback"]
    }
}

impl Params {
    pub fn gbs_config(&self) -> GbsConfig {
        GbsConfig {
            half_x: self.gbs_half_range,
            half_y: self.gbs_half_range,
            min_gain: self.gbs_min_gain,
            confidence: self.gbs_confidence,
            nz: self.gbs_distance_steps.max(1) as usize,
            half_z: if self.gbs_distance_steps > 1 {
                self.gbs_half_distance
            } else {
                0.0
            },
            ..GbsConfig::default()
        }
    }

    /// Whether `model` can serve these parameters: the uncertainty gates need an ensemble's
    /// heads (a model without them would leave the gates silently open), and 3D GBS (checked
    /// when `for_gbs`) needs a model that knows the distance.
    pub fn fits_model(&self, model: &OnnxAccuracyModel, for_gbs: bool) -> Result<(), String> {
        let gated = self.gbs_confidence > 0.0
            || self.ngvs_confidence > 0.0
            || self.ngvs_selection == NgvsSelection::Confident;
        if gated && model.heads() == 0 {
            return Err(format!(
                "it has no uncertainty output (ensemble 'heads'), and the gates are set (gbs_confidence {}, ngvs_confidence {}, ngvs_selection {:?}); use a v2 model or set them to 0 / \"own\"",
                self.gbs_confidence, self.ngvs_confidence, self.ngvs_selection
            ));
        }
        if for_gbs && self.gbs_distance_steps > 1 && !model.distance_aware() {
            return Err(format!(
                "it is planar (displacement [N, 2]) and gbs_distance_steps is {} (3D GBS); use a v2 model or set gbs_distance_steps to 1",
                self.gbs_distance_steps
            ));
        }
        Ok(())
    }

    pub fn ngvs_config(&self, distance: bool) -> NgvsConfig {
        NgvsConfig {
            max_iterations: self.max_iterations as usize,
            threshold: self.gradient_threshold,
            selection: self.ngvs_selection,
            confidence: self.ngvs_confidence,
            distance,
            ..NgvsConfig::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gbs_grid_half_range_reaches_the_grid_and_a_bad_one_is_refused_by_name() {
        let p = Params {
            gbs_half_range: 0.009,
            ..Params::default()
        };
        let g = p.gbs_config();
        assert_eq!((g.half_x, g.half_y), (0.009, 0.009));
        let corners = g.grid();
        assert!(corners.iter().all(|d| d[0].abs() <= 0.009 + 1e-12));
        for bad in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            let err = Params {
                gbs_half_range: bad,
                ..Params::default()
            }
            .validate()
            .unwrap_err();
            assert!(err.contains("gbs_half_range"), "{err}");
        }
    }
}
