//! Seeded polytunnel worlds: a table-top row (legs, gutter, grow bags), strawberry plants along
//! it with random spacing, and per plant berries of five procedural shapes and three classes,
//! calyxes, stems and trifoliate leaves that occlude. The same seed gives the same world.

use std::fmt::Write as _;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::look::{Appearance, Distractor, Look};

/// Berry class ids, as in strawberry_interfaces/msg/StrawberryDetection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BerryClass {
    Ripe = 0,
    Unripe = 1,
    Affected = 2,
}

impl BerryClass {
    pub fn name(self) -> &'static str {
        vision::CLASS_NAMES[self as usize]
    }
}

/// What a world is made of; every field has a default (the thesis's 3-plant scene).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldParams {
    pub plants_per_row: u32,
    /// Mean distance between plant crowns along the row, metres.
    pub plant_spacing: f64,
    /// Uniform jitter of each crown's position along the row, metres.
    pub spacing_jitter: f64,
    pub berries_per_plant_min: u32,
    pub berries_per_plant_max: u32,
    /// Relative frequencies of ripe, unripe and affected berries.
    pub class_mix: [f64; 3],
    /// 0 = leaves stay behind the fruit, 1 = many leaves hang in front of it.
    pub occlusion: f64,
    /// Scene brightness, 0.5 (overcast) to 1.5 (bright sun).
    pub light: f64,
    /// Height of the gutter's top above the floor, metres.
    pub gutter_height: f64,
    /// The fixed look (default) or one drawn from the world's seed (`crate::look`).
    #[serde(skip_serializing_if = "Appearance::is_fixed")]
    pub appearance: Appearance,
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            plants_per_row: 3,
            plant_spacing: 0.30,
            spacing_jitter: 0.04,
            berries_per_plant_min: 3,
            berries_per_plant_max: 6,
            class_mix: [0.5, 0.35, 0.15],
            occlusion: 0.3,
            light: 1.0,
            // Table-top gutters stand 1.0–1.5 m high; 1.35 m puts the fruit where the RV-2AJ on
            // the Thorvald's deck can face it level (see urdf/README.md).
            gutter_height: 1.35,
            appearance: Appearance::Fixed,
        }
    }
}

impl WorldParams {
    pub fn validate(&self) -> Result<(), String> {
        if self.plants_per_row == 0 || self.plants_per_row > 200 {
            return Err(format!(
                "plants_per_row must be 1..=200, got {}",
                self.plants_per_row
            ));
        }
        if self.berries_per_plant_min > self.berries_per_plant_max {
            return Err("berries_per_plant_min > berries_per_plant_max".into());
        }
        if self.class_mix.iter().any(|w| *w < 0.0) || self.class_mix.iter().sum::<f64>() <= 0.0 {
            return Err(format!(
                "class_mix must be non-negative and not all zero: {:?}",
                self.class_mix
            ));
        }
        if !(0.0..=1.0).contains(&self.occlusion) {
            return Err(format!(
                "occlusion must be in [0, 1], got {}",
                self.occlusion
            ));
        }
        if !(0.2..=3.0).contains(&self.light) {
            return Err(format!("light must be in [0.2, 3], got {}", self.light));
        }
        Ok(())
    }
}

/// Number of procedural berry shapes (thesis Table 4.1: five models).
pub const BERRY_SHAPES: usize = 5;

/// One strawberry. The berry hangs from its calyx: `top` is where the calyx sits, the tip points
/// along `axis` (unit, mostly downward).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Berry {
    pub id: u32,
    pub plant: u32,
    pub class: BerryClass,
    pub shape: usize,
    pub top: [f64; 3],
    pub axis: [f64; 3],
    /// Calyx to tip, metres.
    pub length: f64,
    /// Largest diameter, metres.
    pub diameter: f64,
    /// Rotation of the texture and shape about the axis, radians.
    pub spin: f64,
    /// True sugar content, °Brix.
    pub brix: f64,
}

impl Berry {
    /// Radius at fraction `t` of the length (0 = calyx, 1 = tip), over the largest radius.
    pub fn profile(shape: usize, t: f64) -> f64 {
        let t = t.clamp(0.0, 1.0);
        let s = |p: f64| (std::f64::consts::PI * t.powf(p)).sin().max(0.0);
        match shape % BERRY_SHAPES {
            0 => s(0.75).powf(0.6) * (1.0 - 0.35 * t),  // conical
            1 => s(1.0).powf(0.55),                     // globose
            2 => s(0.6).powf(0.7) * (1.0 - 0.55 * t),   // wedge
            3 => s(0.55).powf(0.45) * (1.0 - 0.25 * t), // heart, blunt shoulders
            _ => s(0.85).powf(0.8) * (1.0 - 0.2 * t),   // long conical
        }
    }

    /// Fraction of the length at which the berry is widest.
    pub fn widest_fraction(shape: usize) -> f64 {
        (1..200)
            .map(|i| i as f64 / 200.0)
            .max_by(|a, b| Self::profile(shape, *a).total_cmp(&Self::profile(shape, *b)))
            .unwrap_or(0.4)
    }

    fn max_profile(shape: usize) -> f64 {
        Self::profile(shape, Self::widest_fraction(shape))
    }

    /// Centre of the widest cross-section, world frame.
    pub fn widest_centre(&self) -> [f64; 3] {
        let t = Self::widest_fraction(self.shape) * self.length;
        [0, 1, 2].map(|i| self.top[i] + self.axis[i] * t)
    }

    /// Where the berry's surface is at its widest cross-section, on the side facing `from`
    /// (the thesis's widest region, seen from the robot).
    pub fn widest_region(&self, from: [f64; 3]) -> [f64; 3] {
        let c = self.widest_centre();
        let to_viewer = [from[0] - c[0], from[1] - c[1], from[2] - c[2]];
        // Remove the axial part so the point stays on the widest ring.
        let along: f64 = (0..3).map(|i| to_viewer[i] * self.axis[i]).sum();
        let mut radial = [0, 1, 2].map(|i| to_viewer[i] - along * self.axis[i]);
        let n = radial.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-9);
        radial.iter_mut().for_each(|v| *v /= n);
        [0, 1, 2].map(|i| c[i] + radial[i] * self.diameter / 2.0)
    }
}

/// A trifoliate leaf: three leaflets around the end of a petiole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Leaf {
    pub plant: u32,
    pub centre: [f64; 3],
    /// Leaf blade orientation (w, x, y, z).
    pub quat: [f64; 4],
    /// Leaflet half-length, metres.
    pub size: f64,
    pub shade: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    pub id: u32,
    pub crown: [f64; 3],
}

/// A generated world. Positions in the world frame: x along the row, y from the aisle
/// (negative, where the robot drives) towards the row, z up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub seed: u64,
    pub params: WorldParams,
    pub plants: Vec<Plant>,
    pub berries: Vec<Berry>,
    pub leaves: Vec<Leaf>,
    /// Main light direction and intensity.
    pub sun_dir: [f64; 3],
    pub sun_intensity: f64,
    /// The drawn look (`None`: the fixed look).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub look: Option<Look>,
}

fn pick_class(rng: &mut StdRng, mix: &[f64; 3]) -> BerryClass {
    let total: f64 = mix.iter().sum();
    let mut r = rng.random::<f64>() * total;
    for (i, w) in mix.iter().enumerate() {
        if r < *w {
            return [BerryClass::Ripe, BerryClass::Unripe, BerryClass::Affected][i];
        }
        r -= w;
    }
    BerryClass::Ripe
}

fn normalise(v: [f64; 3]) -> [f64; 3] {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    v.map(|x| x / n)
}

pub(crate) fn quat_from_euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Rotation taking +z to `v` (w, x, y, z).
fn quat_z_to(v: [f64; 3]) -> [f64; 4] {
    let v = normalise(v);
    let dot = v[2];
    if dot < -0.999_999 {
        return [0.0, 1.0, 0.0, 0.0];
    }
    let axis = [-v[1], v[0], 0.0];
    let q = [1.0 + dot, axis[0], axis[1], axis[2]];
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / n)
}

impl World {
    pub fn generate(seed: u64, params: &WorldParams) -> Result<World, String> {
        params.validate()?;
        let mut rng = StdRng::seed_from_u64(seed);
        let p = params;
        let row_length = p.plants_per_row as f64 * p.plant_spacing;
        let mut plants = Vec::new();
        let mut berries = Vec::new();
        let mut leaves = Vec::new();
        for i in 0..p.plants_per_row {
            let x = (i as f64 + 0.5) * p.plant_spacing - row_length / 2.0
                + rng.random_range(-1.0..=1.0) * p.spacing_jitter;
            let crown = [
                x,
                0.05 + rng.random_range(-0.02..0.02),
                p.gutter_height + 0.12,
            ];
            plants.push(Plant { id: i, crown });

            // Leaves: a canopy above and behind the crown; with occlusion, some droop in front
            // of the fruit, towards the aisle.
            let canopy = 9 + rng.random_range(0..5);
            for _ in 0..canopy {
                let yaw = rng.random_range(0.0..std::f64::consts::TAU);
                let reach = rng.random_range(0.06..0.16);
                let centre = [
                    crown[0] + reach * yaw.cos(),
                    crown[1] + 0.03 + reach * yaw.sin().abs() * 0.6,
                    crown[2] + rng.random_range(0.03..0.14),
                ];
                leaves.push(Leaf {
                    plant: i,
                    centre,
                    quat: quat_from_euler(
                        rng.random_range(-0.5..0.5),
                        rng.random_range(-0.5..0.5),
                        yaw,
                    ),
                    size: rng.random_range(0.025..0.04),
                    shade: rng.random_range(0.0..1.0),
                });
            }
            let hanging =
                (p.occlusion * 5.0).round() as u32 + u32::from(rng.random::<f64>() < p.occlusion);
            for _ in 0..hanging {
                let centre = [
                    crown[0] + rng.random_range(-0.12..0.12),
                    crown[1] - rng.random_range(0.08..0.16),
                    p.gutter_height - rng.random_range(0.02..0.20),
                ];
                leaves.push(Leaf {
                    plant: i,
                    centre,
                    // Blades roughly facing the aisle.
                    quat: quat_from_euler(
                        std::f64::consts::FRAC_PI_2 + rng.random_range(-0.6..0.6),
                        rng.random_range(-0.4..0.4),
                        rng.random_range(-0.6..0.6),
                    ),
                    size: rng.random_range(0.025..0.04),
                    shade: rng.random_range(0.0..1.0),
                });
            }

            // Berries hang over the gutter's aisle side at varying heights (the thesis modified
            // the generator for this), spread along the row so that they rarely touch.
            let n = rng.random_range(p.berries_per_plant_min..=p.berries_per_plant_max);
            for k in 0..n {
                let class = pick_class(&mut rng, &p.class_mix);
                let diameter = match class {
                    BerryClass::Unripe => rng.random_range(0.018..0.030),
                    _ => rng.random_range(0.024..0.038),
                };
                let length = diameter * rng.random_range(1.05..1.45);
                let slot = (k as f64 + 0.5) / n as f64 - 0.5;
                let top = [
                    crown[0] + slot * p.plant_spacing * 0.8 + rng.random_range(-0.01..0.01),
                    crown[1] - 0.17 - rng.random_range(0.0..0.05),
                    p.gutter_height - 0.02 - rng.random_range(0.0..0.22),
                ];
                let axis = normalise([
                    rng.random_range(-0.35..0.35),
                    rng.random_range(-0.35..0.2),
                    -1.0,
                ]);
                let brix = match class {
                    BerryClass::Ripe => rng.random_range(7.0..11.5),
                    BerryClass::Unripe => rng.random_range(3.5..6.5),
                    BerryClass::Affected => rng.random_range(4.0..9.0),
                };
                berries.push(Berry {
                    id: berries.len() as u32,
                    plant: i,
                    class,
                    shape: rng.random_range(0..BERRY_SHAPES),
                    top,
                    axis,
                    length,
                    diameter,
                    spin: rng.random_range(0.0..std::f64::consts::TAU),
                    brix,
                });
            }
        }
        let sun_dir = normalise([
            rng.random_range(-0.5..0.5),
            rng.random_range(0.2..0.8),
            -1.0,
        ]);
        let sun_intensity = p.light * rng.random_range(0.85..1.15);
        let crowns: Vec<[f64; 3]> = plants.iter().map(|p| p.crown).collect();
        let look = Look::draw(seed, p.appearance, &crowns, p.gutter_height);
        Ok(World {
            seed,
            params: p.clone(),
            plants,
            berries,
            leaves,
            sun_dir,
            sun_intensity,
            look,
        })
    }

    /// The world compiled into a MuJoCo model with `extra`, its look's textures painted.
    pub fn compile(&self, extra: &ModelExtras) -> Result<mujoco_rs::prelude::MjModel, String> {
        let mut model = mujoco_rs::prelude::MjModel::from_xml_string(&self.to_mjcf(extra))
            .map_err(|e| format!("{e:?}"))?;
        if let Some(look) = &self.look {
            look.paint(&mut model);
        }
        Ok(model)
    }

    /// The world as MJCF: static geometry (no joints), textured berry meshes, lights, plus
    /// `extra` (the robot, cameras, actuators).
    pub fn to_mjcf(&self, extra: &ModelExtras) -> String {
        let mut x = String::new();
        let li = self.sun_intensity;
        let look = self.look.as_ref();
        let ambient = look.map_or(1.0, |l| l.ambient);
        // Hard shadows need a shadow map; the fixed look has none (llvmpipe time).
        let shadow_size = if look.is_some_and(|l| l.shadows) {
            1024
        } else {
            0
        };
        let _ = write!(
            x,
            r#"<mujoco model="polytunnel seed {seed}">
  <compiler angle="radian" eulerseq="XYZ"/>
  <option timestep="0.002" gravity="0 0 -9.81" integrator="implicitfast"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="{shadow_size}" offsamples="0" numslices="12" numstacks="8" numquads="1"/>
    <headlight ambient="{a:.3} {a:.3} {a:.3}" diffuse="{d:.3} {d:.3} {d:.3}" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
  </visual>
  <!-- Clip planes scale with the model's extent: fix it so the tunnel's size cannot push the
       near plane (znear x extent = 2 cm) past the fruit. -->
  <statistic extent="2" center="0 0 1"/>
  <asset>
"#,
            seed = self.seed,
            a = 0.25 * li * ambient,
            d = 0.35 * li,
        );
        match look {
            Some(look) => x.push_str(&look.assets()),
            None => self.fixed_assets(&mut x),
        }
        // MuJoCo scales meshes per asset, so each berry gets its own scaled copy of its shape.
        let shapes: Vec<String> = (0..BERRY_SHAPES).map(berry_mesh_data).collect();
        for berry in &self.berries {
            let r = berry.diameter / 2.0;
            let _ = writeln!(
                x,
                r#"    <mesh name="berry_{}" scale="{r:.5} {r:.5} {:.5}" {}/>"#,
                berry.id, berry.length, shapes[berry.shape]
            );
        }
        let leaves: Vec<&Leaf> = match look {
            Some(look) => self.leaves.iter().chain(&look.back_leaves).collect(),
            None => self.leaves.iter().collect(),
        };
        if look.is_some() {
            // Serrated leaflets, one scaled mesh per leaf (MuJoCo scales meshes per asset).
            let leaflet = crate::look::serrated_leaflet_mesh(0.002);
            for (i, leaf) in leaves.iter().enumerate() {
                let s = leaf.size;
                let _ = writeln!(
                    x,
                    r#"    <mesh name="leaflet_{i}" scale="{s:.4} {:.4} 1" {leaflet}/>"#,
                    s * 0.7
                );
            }
        }
        x.push_str(&extra.assets);
        x.push_str("  </asset>\n  <worldbody>\n");
        self.worldbody(&mut x, &leaves);
        x.push_str(&extra.worldbody);
        x.push_str("  </worldbody>\n");
        if !extra.actuators.is_empty() {
            x.push_str("  <actuator>\n");
            x.push_str(&extra.actuators);
            x.push_str("  </actuator>\n");
        }
        x.push_str("</mujoco>\n");
        x
    }

    /// The fixed look's textures and materials.
    fn fixed_assets(&self, x: &mut String) {
        let _ = write!(
            x,
            r#"    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.85 0.88 0.9" rgb2="0.6 0.65 0.7" width="64" height="64"/>
    <texture name="soil" type="2d" builtin="flat" rgb1="0.36 0.28 0.2" mark="random" random="0.2" markrgb="0.45 0.36 0.26" width="256" height="256"/>
    <material name="soil" texture="soil" texrepeat="20 20"/>
    <material name="gutter" rgba="0.12 0.12 0.13 1"/>
    <material name="bag" rgba="0.9 0.9 0.88 1"/>
    <material name="metal" rgba="0.55 0.57 0.6 1"/>
    <material name="stem" rgba="0.35 0.5 0.2 1"/>
    <material name="calyx" rgba="0.2 0.45 0.12 1"/>
"#
        );
        // Seven berry textures (thesis Table 4.1): achenes as random marks.
        let textures: [(&str, [f64; 3], [f64; 3], f64); 7] = [
            ("ripe_0", [0.78, 0.04, 0.06], [0.95, 0.82, 0.3], 0.025),
            ("ripe_1", [0.62, 0.02, 0.05], [0.9, 0.75, 0.25], 0.025),
            ("ripe_2", [0.85, 0.15, 0.08], [0.95, 0.85, 0.35], 0.025),
            ("unripe_0", [0.86, 0.92, 0.62], [0.55, 0.65, 0.25], 0.03),
            ("unripe_1", [0.93, 0.85, 0.7], [0.75, 0.7, 0.3], 0.03),
            // Grey mould (Botrytis) over a dull red-brown: large pale patches.
            ("affected_0", [0.42, 0.16, 0.1], [0.78, 0.78, 0.74], 0.35),
            ("affected_1", [0.3, 0.12, 0.08], [0.55, 0.5, 0.45], 0.45),
        ];
        for (name, rgb, mark, density) in textures {
            let _ = writeln!(
                x,
                r#"    <texture name="{name}" type="2d" builtin="flat" rgb1="{} {} {}" mark="random" random="{density}" markrgb="{} {} {}" width="256" height="256"/>
    <material name="{name}" texture="{name}" specular="0.3" shininess="0.5"/>"#,
                rgb[0], rgb[1], rgb[2], mark[0], mark[1], mark[2]
            );
        }
        for shade in 0..4 {
            let g = 0.3 + 0.08 * shade as f64;
            let _ = writeln!(
                x,
                r#"    <texture name="leaf_{shade}" type="2d" builtin="gradient" rgb1="{:.3} {:.3} {:.3}" rgb2="{:.3} {:.3} {:.3}" mark="edge" markrgb="0.5 0.7 0.3" width="64" height="64"/>
    <material name="leaf_{shade}" texture="leaf_{shade}" specular="0.1"/>"#,
                0.12,
                g + 0.1,
                0.08,
                0.18,
                g,
                0.1
            );
        }
    }

    /// The static scene: light, floor, tunnel, the row, plants, leaves and berries.
    fn worldbody(&self, x: &mut String, leaves: &[&Leaf]) {
        let p = &self.params;
        let li = self.sun_intensity;
        let look = self.look.as_ref();
        // The floor's third size is MuJoCo's render grid spacing: at 0.1 m the 40 m floor was
        // 160,000 quads of vertex work every frame (a third of a llvmpipe frame); its lights
        // are directional and it casts no shadow, so 5 m changes floor pixels by at most one
        // level of 255 and its depth by under 1e-5 (rounding), nothing else.
        let sun = look.map_or([1.0; 3], |l| l.sun_rgb).map(|c| c * 0.55 * li);
        let _ = writeln!(
            x,
            r#"    <light name="sun" directional="true" pos="0 0 5" dir="{:.3} {:.3} {:.3}" diffuse="{:.3} {:.3} {:.3}" castshadow="{}"/>
    <geom name="floor" type="plane" size="20 20 5" material="soil" contype="0" conaffinity="0"/>"#,
            self.sun_dir[0],
            self.sun_dir[1],
            self.sun_dir[2],
            sun[0],
            sun[1],
            sun[2],
            look.is_some_and(|l| l.shadows),
        );
        // The polytunnel: plastic sides and roof, so the camera sees a tunnel, not an open sky.
        let (wall, roof) = match look {
            Some(_) => (r#"material="plastic""#, r#"material="plastic""#),
            None => (r#"rgba="0.82 0.85 0.82 1""#, r#"rgba="0.9 0.92 0.9 1""#),
        };
        let _ = writeln!(
            x,
            r#"    <geom name="tunnel_far" type="box" pos="0 2.3 1.4" size="12 0.01 1.4" {wall} contype="0" conaffinity="0"/>
    <geom name="tunnel_near" type="box" pos="0 -2.8 1.4" size="12 0.01 1.4" {wall} contype="0" conaffinity="0"/>
    <geom name="tunnel_roof" type="box" pos="0 -0.25 2.8" size="12 2.6 0.01" {roof} contype="0" conaffinity="0"/>"#
        );
        if let Some(distance) = look.and_then(|l| l.next_row) {
            // The next row behind this one: its gutter and a wall of foliage above it.
            let _ = writeln!(
                x,
                r#"    <geom name="next_row_gutter" type="box" pos="0 {:.3} {:.3}" size="12 0.12 0.04" material="gutter" contype="0" conaffinity="0"/>
    <geom name="next_row_foliage" type="box" pos="0 {:.3} {:.3}" size="12 0.02 0.35" material="next_row" contype="0" conaffinity="0"/>"#,
                0.05 + distance,
                p.gutter_height - 0.04,
                0.05 + distance - 0.12,
                p.gutter_height - 0.05,
            );
        }
        // The row: a gutter on legs with grow bags on it.
        let half = (p.plants_per_row as f64 * p.plant_spacing) / 2.0 + 0.4;
        let h = p.gutter_height;
        let _ = writeln!(
            x,
            r#"    <geom name="gutter" type="box" pos="0 0.05 {:.3}" size="{half:.3} 0.12 0.04" material="gutter" contype="0" conaffinity="0"/>"#,
            h - 0.04
        );
        let mut leg_x = -half + 0.1;
        while leg_x < half {
            let _ = writeln!(
                x,
                r#"    <geom type="cylinder" pos="{leg_x:.3} 0.05 {:.3}" size="0.015 {:.3}" material="metal" contype="0" conaffinity="0"/>"#,
                (h - 0.08) / 2.0,
                (h - 0.08) / 2.0
            );
            leg_x += 1.2;
        }
        let _ = writeln!(
            x,
            r#"    <geom name="grow_bag" type="box" pos="0 0.06 {:.3}" size="{:.3} 0.1 0.05" material="bag" contype="0" conaffinity="0"/>"#,
            h + 0.05,
            half - 0.05
        );
        for plant in &self.plants {
            let c = plant.crown;
            let _ = writeln!(
                x,
                r#"    <geom name="crown_{}" type="ellipsoid" pos="{:.4} {:.4} {:.4}" size="0.03 0.03 0.02" material="stem" contype="0" conaffinity="0"/>"#,
                plant.id, c[0], c[1], c[2]
            );
        }
        for (i, leaf) in leaves.iter().enumerate() {
            let c = leaf.centre;
            let q = leaf.quat;
            let s = leaf.size;
            let m = (leaf.shade * 3.99) as usize;
            // The fixed look's leaflets are flat ellipsoids, a drawn look's serrated meshes.
            let (kind, size) = match look {
                Some(_) => (format!(r#"type="mesh" mesh="leaflet_{i}""#), String::new()),
                None => (
                    r#"type="ellipsoid""#.to_owned(),
                    format!(r#" size="{:.4} {:.4} 0.0015""#, s, s * 0.7),
                ),
            };
            let _ = writeln!(
                x,
                r#"    <body name="leaf_{i}" pos="{:.4} {:.4} {:.4}" quat="{:.4} {:.4} {:.4} {:.4}">
      <geom name="leaf_{i}_a" {kind} pos="{:.4} 0 0"{size} material="leaf_{m}" contype="0" conaffinity="0"/>
      <geom name="leaf_{i}_b" {kind} pos="{:.4} {:.4} 0" euler="0 0 1.9"{size} material="leaf_{m}" contype="0" conaffinity="0"/>
      <geom name="leaf_{i}_c" {kind} pos="{:.4} {:.4} 0" euler="0 0 -1.9"{size} material="leaf_{m}" contype="0" conaffinity="0"/>
    </body>"#,
                c[0],
                c[1],
                c[2],
                q[0],
                q[1],
                q[2],
                q[3],
                s,
                -0.3 * s,
                0.9 * s,
                -0.3 * s,
                -0.9 * s,
            );
        }
        for berry in &self.berries {
            let material = match look {
                Some(_) => Look::skin_name(berry.class as usize, berry.id),
                None => material_of(berry),
            };
            let _ = writeln!(
                x,
                "{}",
                berry_bodies(berry, &self.plants[berry.plant as usize], &material)
            );
        }
        if let Some(look) = look {
            distractors(x, look, p, half);
        }
    }
}

/// The look's things that are not fruit: an irrigation pipe along the gutter's aisle edge with
/// a dripper line down to each plant, twine from the roof wire, labels and truss clips.
fn distractors(x: &mut String, look: &Look, p: &WorldParams, half: f64) {
    let h = p.gutter_height;
    if look.pipe {
        let _ = writeln!(
            x,
            r#"    <geom name="pipe" type="cylinder" pos="0 -0.082 {:.3}" euler="0 1.5708 0" size="0.008 {half:.3}" material="pipe" contype="0" conaffinity="0"/>"#,
            h + 0.005
        );
    }
    for (k, d) in look.distractors.iter().enumerate() {
        let _ = match d {
            Distractor::Label { pos, yaw, rgb } => writeln!(
                x,
                r#"    <geom name="label_{k}" type="box" pos="{:.4} {:.4} {:.4}" euler="0 0 {yaw:.3}" size="0.012 0.001 0.03" rgba="{:.3} {:.3} {:.3} 1" contype="0" conaffinity="0"/>"#,
                pos[0], pos[1], pos[2], rgb[0], rgb[1], rgb[2]
            ),
            Distractor::Clip { pos, rgb } => writeln!(
                x,
                r#"    <geom name="clip_{k}" type="box" pos="{:.4} {:.4} {:.4}" size="0.006 0.004 0.008" rgba="{:.3} {:.3} {:.3} 1" contype="0" conaffinity="0"/>"#,
                pos[0], pos[1], pos[2], rgb[0], rgb[1], rgb[2]
            ),
            Distractor::String { x: sx, y: sy } => writeln!(
                x,
                r#"    <geom name="twine_{k}" type="capsule" fromto="{sx:.4} {sy:.4} {:.3} {sx:.4} {sy:.4} 2.6" size="0.0012" material="twine" contype="0" conaffinity="0"/>"#,
                h + 0.1
            ),
        };
    }
}

/// MJCF spliced into a world's model: assets, worldbody elements and actuators.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelExtras {
    pub assets: String,
    pub worldbody: String,
    pub actuators: String,
}

impl ModelExtras {
    /// Only worldbody elements (a camera, say).
    pub fn worldbody(xml: &str) -> ModelExtras {
        ModelExtras {
            worldbody: xml.to_owned(),
            ..Default::default()
        }
    }
}

fn material_of(berry: &Berry) -> String {
    let variants = match berry.class {
        BerryClass::Ripe => 3,
        _ => 2,
    };
    format!("{}_{}", berry.class.name(), (berry.id as usize) % variants)
}

/// The berry mesh attributes (unit largest radius and unit length, calyx at the origin, tip at
/// -z), with texture coordinates so the achene texture wraps around it. Triangles wind
/// counter-clockwise seen from outside: the renderer culls back faces, so inward winding would
/// show the far side of the berry (and its depth) instead of the near one.
fn berry_mesh_data(shape: usize) -> String {
    const RINGS: usize = 18;
    const SEGMENTS: usize = 20;
    let max = Berry::max_profile(shape);
    let mut vertex = String::new();
    let mut texcoord = String::new();
    let mut face = String::new();
    // Poles: top (t = 0) and tip (t = 1).
    let _ = write!(vertex, "0 0 0 ");
    let _ = write!(texcoord, "0.5 0 ");
    for ring in 1..RINGS {
        let t = ring as f64 / RINGS as f64;
        let r = Berry::profile(shape, t) / max;
        for seg in 0..SEGMENTS {
            let a = seg as f64 / SEGMENTS as f64 * std::f64::consts::TAU;
            let _ = write!(vertex, "{:.4} {:.4} {:.4} ", r * a.cos(), r * a.sin(), -t);
            let _ = write!(texcoord, "{:.4} {:.4} ", seg as f64 / SEGMENTS as f64, t);
        }
    }
    let tip = 1 + (RINGS - 1) * SEGMENTS;
    let _ = write!(vertex, "0 0 -1");
    let _ = write!(texcoord, "0.5 1");
    let at = |ring: usize, seg: usize| 1 + (ring - 1) * SEGMENTS + seg % SEGMENTS;
    for seg in 0..SEGMENTS {
        let _ = write!(face, "0 {} {} ", at(1, seg), at(1, seg + 1));
        let _ = write!(
            face,
            "{tip} {} {} ",
            at(RINGS - 1, seg + 1),
            at(RINGS - 1, seg)
        );
    }
    for ring in 1..RINGS - 1 {
        for seg in 0..SEGMENTS {
            let (a, b, c, d) = (
                at(ring, seg),
                at(ring, seg + 1),
                at(ring + 1, seg),
                at(ring + 1, seg + 1),
            );
            let _ = write!(face, "{a} {d} {b} {a} {c} {d} ");
        }
    }
    format!(
        r#"vertex="{}" texcoord="{}" face="{}""#,
        vertex.trim(),
        texcoord.trim(),
        face.trim()
    )
}

fn berry_bodies(berry: &Berry, plant: &Plant, material: &str) -> String {
    let q = quat_z_to([-berry.axis[0], -berry.axis[1], -berry.axis[2]]);
    let t = berry.top;
    let r = berry.diameter / 2.0;
    let mut x = format!(
        r#"    <body name="berry_{id}" pos="{:.4} {:.4} {:.4}" quat="{:.5} {:.5} {:.5} {:.5}">
      <body euler="0 0 {spin:.4}">
        <geom name="berry_{id}" type="mesh" mesh="berry_{id}" material="{mat}" contype="0" conaffinity="0"/>
"#,
        t[0],
        t[1],
        t[2],
        q[0],
        q[1],
        q[2],
        q[3],
        id = berry.id,
        spin = berry.spin,
        mat = material,
    );
    // Calyx: sepals radiating from the top.
    for k in 0..7 {
        let a = k as f64 / 7.0 * std::f64::consts::TAU;
        let _ = writeln!(
            x,
            r#"        <geom name="calyx_{}_{k}" type="ellipsoid" pos="{:.4} {:.4} 0.001" euler="0 0.35 {a:.3}" size="{:.4} {:.4} 0.0012" material="calyx" contype="0" conaffinity="0"/>"#,
            berry.id,
            0.55 * r * a.cos(),
            0.55 * r * a.sin(),
            0.6 * r,
            0.22 * r
        );
    }
    x.push_str("      </body>\n    </body>\n");
    // The truss drapes over the gutter's aisle edge, then hangs down to the calyx.
    let c = plant.crown;
    let edge = [t[0] * 0.7 + c[0] * 0.3, -0.075, c[2] - 0.1];
    for (k, (from, to)) in [
        ([c[0], c[1] - 0.03, c[2] - 0.01], edge),
        (edge, [t[0], t[1], t[2] + 0.004]),
    ]
    .iter()
    .enumerate()
    {
        let _ = writeln!(
            x,
            r#"    <geom name="stem_{}_{k}" type="capsule" fromto="{:.4} {:.4} {:.4} {:.4} {:.4} {:.4}" size="0.0015" material="stem" contype="0" conaffinity="0"/>"#,
            berry.id, from[0], from[1], from[2], to[0], to[1], to[2]
        );
    }
    x
}
