//! Test doubles: a robot that moves in a plane in front of one berry and a model whose
//! accuracy is a known smooth field over the robot's offset.

use std::cell::Cell;
use std::ops::ControlFlow;
use std::rc::Rc;

use crate::{AccuracyModel, Observation, Prediction, Result, Robot, ServoError, View};

pub fn go_on() -> ControlFlow<()> {
    ControlFlow::Continue(())
}

pub struct PlaneRobot {
    berry: [f64; 3],
    others: Vec<[f64; 3]>,
    error: f64,
    shrink: bool,
    reachable: bool,
    reach: f64,
    has_view: bool,
    observations: usize,
    offset: Rc<Cell<[f64; 2]>>,
    pub approached: Vec<[f64; 3]>,
    pub offsets: Vec<[f64; 2]>,
}

impl PlaneRobot {
    pub fn new(berry: [f64; 3]) -> PlaneRobot {
        PlaneRobot {
            berry,
            others: vec![],
            error: 0.0,
            shrink: true,
            reachable: true,
            reach: f64::INFINITY,
            has_view: true,
            observations: 0,
            offset: Rc::new(Cell::new([0.0, 0.0])),
            approached: vec![],
            offsets: vec![],
        }
    }
    /// The first observation is off by `e` along x; each later one by half the previous.
    pub fn with_estimate_error(mut self, e: f64) -> Self {
        self.error = e;
        self
    }
    /// The error alternates in sign and never shrinks.
    pub fn no_shrink(mut self) -> Self {
        self.shrink = false;
        self
    }
    pub fn with_others(mut self, others: Vec<[f64; 3]>) -> Self {
        self.others = others;
        self
    }
    pub fn unreachable(mut self) -> Self {
        self.reachable = false;
        self
    }
    /// Offsets farther than `r` from the approach pose are unreachable.
    pub fn reach(mut self, r: f64) -> Self {
        self.reach = r;
        self
    }
    pub fn blind(mut self) -> Self {
        self.has_view = false;
        self
    }
    pub fn sharing(mut self, offset: Rc<Cell<[f64; 2]>>) -> Self {
        self.offset = offset;
        self
    }
    pub fn current(&self) -> [f64; 2] {
        self.offset.get()
    }
}

impl Robot for PlaneRobot {
    fn approach(&mut self, target: [f64; 3], _rho: f64) -> Result<()> {
        if !self.reachable {
            return Err(ServoError::Unreachable("joint 2 beyond its limit".into()));
        }
        self.approached.push(target);
        self.offset.set([0.0, 0.0]);
        Ok(())
    }
    fn offset(&mut self, offset: [f64; 2]) -> Result<()> {
        if offset[0].hypot(offset[1]) > self.reach {
            return Err(ServoError::Unreachable(format!(
                "offset {offset:?} beyond reach"
            )));
        }
        self.offsets.push(offset);
        self.offset.set(offset);
        Ok(())
    }
    fn observe(&mut self) -> Result<Observation> {
        let n = self.observations as i32;
        self.observations += 1;
        let e = if self.shrink {
            self.error / 2f64.powi(n)
        } else if n % 2 == 0 {
            self.error
        } else {
            -self.error
        };
        let mut berries = vec![[self.berry[0] + e, self.berry[1], self.berry[2]]];
        berries.extend(self.others.iter().copied());
        Ok(Observation {
            berries,
            view: self.has_view.then(|| offset_view(self.offset.get())),
        })
    }
}

/// The "image" a [`PlaneRobot`] sees: its offset, as two f32 in the first 8 bytes.
fn offset_view(offset: [f64; 2]) -> View {
    let mut rgb = vec![0u8; 12];
    rgb[..4].copy_from_slice(&(offset[0] as f32).to_le_bytes());
    rgb[4..8].copy_from_slice(&(offset[1] as f32).to_le_bytes());
    View::new(2, rgb).expect("view")
}

fn view_offset(view: &View) -> Option<[f64; 2]> {
    let f = |i: usize| -> Option<f64> {
        Some(f32::from_le_bytes(view.rgb.get(i..i + 4)?.try_into().ok()?) as f64)
    };
    Some([f(0)?, f(4)?])
}

/// accuracy = exp(-|offset + d - optimum|² / (2 σ²)) with σ = 1 cm, the offset read from the
/// view (where the robot was when it took it), else from the shared robot offset.
pub struct FieldModel {
    optimum: [f64; 2],
    offset: Rc<Cell<[f64; 2]>>,
    fail: bool,
    nan: bool,
    /// Five heads that disagree by this much per metre of displacement (0: no heads).
    disagreement: f64,
}

impl FieldModel {
    pub fn new(optimum: [f64; 2], offset: Rc<Cell<[f64; 2]>>) -> FieldModel {
        FieldModel {
            optimum,
            offset,
            fail: false,
            nan: false,
            disagreement: 0.0,
        }
    }
    /// An ensemble of five heads whose answers spread by `per_m` × |displacement| (and whose
    /// gradients spread by `per_m`): the farther the displacement, the less they agree.
    pub fn with_heads(mut self, per_m: f64) -> Self {
        self.disagreement = per_m;
        self
    }
    pub fn failing(mut self) -> Self {
        self.fail = true;
        self
    }
    pub fn nan(mut self) -> Self {
        self.nan = true;
        self
    }
}

impl AccuracyModel for FieldModel {
    fn predict(&mut self, view: &View, displacements: &[[f64; 2]]) -> Result<Vec<Prediction>> {
        if self.fail {
            return Err(ServoError::Model("session lost".into()));
        }
        let s2 = 0.01f64.powi(2);
        let o = view_offset(view).unwrap_or_else(|| self.offset.get());
        Ok(displacements
            .iter()
            .map(|d| {
                let (ex, ey) = (o[0] + d[0] - self.optimum[0], o[1] + d[1] - self.optimum[1]);
                let a = (-(ex * ex + ey * ey) / (2.0 * s2)).exp();
                let a = if self.nan { f64::NAN } else { a };
                let mut p = Prediction::new(a, [-a * ex / s2, -a * ey / s2]);
                if self.disagreement > 0.0 {
                    let mut heads = crate::Heads {
                        count: 5,
                        accuracy: [0.0; crate::MAX_HEADS],
                        gradient: [[0.0; 3]; crate::MAX_HEADS],
                    };
                    let r = d[0].hypot(d[1]);
                    for (k, c) in [-1.0, -0.5, 0.0, 0.5, 1.0].into_iter().enumerate() {
                        heads.accuracy[k] = a + c * self.disagreement * r;
                        heads.gradient[k] = [
                            p.gradient[0] + c * self.disagreement,
                            p.gradient[1] - c * self.disagreement,
                            0.0,
                        ];
                    }
                    p.heads = Some(heads);
                }
                p
            })
            .collect())
    }
}
