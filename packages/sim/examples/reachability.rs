//! Which berries of a world the camera can face at ρ = 28 cm (inspection axis at berry height).
use nalgebra::{Point3, Vector3};
fn main() {
    let seed: u64 = std::env::args().nth(1).map_or(11, |s| s.parse().unwrap());
    let sim = sim::Sim::new(seed, &sim::world::WorldParams::default()).unwrap();
    let base = sim.frame_pose("base_link").unwrap();
    let mut ok = 0;
    for b in &sim.world.berries {
        let c = b.widest_centre();
        let p = base.inverse() * Point3::new(c[0], c[1], c[2]);
        // Face the berry along the horizontal line from the waist axis (j1 sets the yaw).
        let dir = Vector3::new(p.x - 0.55, p.y, 0.0).normalize();
        let cam = Vector3::new(p.x, p.y, p.z + 0.055) - dir * 0.28;
        let q = sim::scan::camera_ik(&sim.kinematics, cam, dir).ok();
        ok += q.is_some() as usize;
        println!(
            "berry {:>2} at base ({:.3}, {:.3}, {:.3}): {:?}",
            b.id,
            p.x,
            p.y,
            p.z,
            q.map(|q| q.map(|v| (v * 100.0).round() / 100.0))
        );
    }
    println!("{ok}/{} reachable", sim.world.berries.len());
}
