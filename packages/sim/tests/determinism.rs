//! Determinism, as copper-rs tests it: a seeded run is recorded (its commands and a digest of
//! every output) to a file, then re-simulated from the seed and the recorded commands alone;
//! every output is the same to the bit. Outputs: the rendered colour, depth and segmentation
//! with the D435 noise sim_node adds (seeded as sim_node seeds it), the arm's joint state,
//! the base pose and the spectrometer reading.

use rand::SeedableRng;
use rand::rngs::StdRng;
use serde_json::{Value, json};
use sim::world::WorldParams;
use sim::{HOME, Sim};

const SEED: u64 = 2026;
/// Control and sensor period: the camera at 10 Hz of sim time.
const PERIOD: f64 = 0.1;
const STEPS: usize = 12;

/// Floats as their bits: serde_json's default float parsing may be an ulp off, and one ulp
/// in a command is another trajectory.
fn bits<const N: usize>(v: [f64; N]) -> [u64; N] {
    v.map(f64::to_bits)
}

fn floats<const N: usize>(v: &Value) -> [f64; N] {
    let b: Vec<u64> = serde_json::from_value(v.clone()).unwrap();
    std::array::from_fn(|i| f64::from_bits(b[i]))
}

/// The commands of a run: arm targets and base poses at sim times.
fn script(sim: &Sim) -> Vec<Value> {
    let berry = sim.world.berries[0].widest_centre();
    let facing = sim.facing(berry, 0.28).unwrap_or(HOME);
    vec![
        json!({"t": 0.0, "arm": bits(HOME)}),
        json!({"t": 0.3, "arm": bits(facing)}),
        json!({"t": 0.7, "base": bits([0.05, 0.0, 0.02])}),
        json!({"t": 0.9, "arm": bits(HOME)}),
    ]
}

fn digest(bytes: &[u8]) -> String {
    format!("{:x}", md5::compute(bytes))
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Runs `commands` on a fresh sim of `SEED`; one digest record per sensor period.
fn run(commands: &[Value]) -> Vec<Value> {
    let mut sim = Sim::new(SEED, &WorldParams::default()).unwrap();
    let mut noise = StdRng::seed_from_u64(SEED ^ 0x1a6e_5eed);
    let mut outputs = Vec::new();
    for step in 0..STEPS {
        let t = step as f64 * PERIOD;
        for c in commands
            .iter()
            .filter(|c| (c["t"].as_f64().unwrap() - t).abs() < 1e-9)
        {
            if let Some(q) = c.get("arm") {
                sim.set_arm_targets(&floats::<5>(q));
            }
            if let Some(b) = c.get("base") {
                let b = floats::<3>(b);
                sim.set_base_pose(mobile_base::Pose2 {
                    x: b[0],
                    y: b[1],
                    yaw: b[2],
                });
            }
        }
        sim.step(PERIOD);
        let mut frame = sim.render().unwrap();
        camera::add_color_noise(&mut frame.rgb, camera::THESIS_COLOR_NOISE_STD, &mut noise);
        camera::add_depth_noise(
            &mut frame.depth,
            &camera::DepthNoise::thesis_d435(),
            &mut noise,
        );
        let reading = sim.spectrometer_reading().unwrap();
        let q = sim.arm_positions();
        let base = sim.base_pose();
        outputs.push(json!({
            "t": sim.time().to_bits(),
            "rgb": digest(&frame.rgb),
            "depth": digest(&f32_bytes(&frame.depth)),
            "segmentation": digest(&frame.geom.iter().flat_map(|g| g.to_le_bytes()).collect::<Vec<u8>>()),
            "arm": bits(q),
            "base": [base.x.to_bits(), base.y.to_bits(), base.yaw.to_bits()],
            "accuracy": reading.accuracy.to_bits(),
        }));
    }
    outputs
}

#[test]
fn a_recorded_run_re_simulates_to_identical_outputs() {
    let sim = Sim::new(SEED, &WorldParams::default()).unwrap();
    let commands = script(&sim);
    drop(sim);
    let recorded = run(&commands);
    let file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(
        file.path(),
        serde_json::to_string(&json!({"seed": SEED, "commands": commands, "outputs": recorded}))
            .unwrap(),
    )
    .unwrap();

    let recording: Value =
        serde_json::from_str(&std::fs::read_to_string(file.path()).unwrap()).unwrap();
    let replayed = run(recording["commands"].as_array().unwrap());
    let expected = recording["outputs"].as_array().unwrap();
    assert_eq!(replayed.len(), expected.len());
    for (got, want) in replayed.iter().zip(expected) {
        assert_eq!(
            got,
            want,
            "at step {}",
            f64::from_bits(want["t"].as_u64().unwrap())
        );
    }
    // The run did something: the arm moved and the images changed along the way.
    let first = &recorded[0];
    let last = &recorded[STEPS - 1];
    assert_ne!(recorded[2]["arm"], recorded[6]["arm"]);
    assert_ne!(first["rgb"], recorded[6]["rgb"]);
    assert_ne!(first["base"], last["base"]);
}
