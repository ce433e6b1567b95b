//! Camera reach of the arm: positions (base_link) where the D435 can look level at the row.
use nalgebra::Vector3;
fn main() {
    let d = kinematics::Kinematics::load_default().unwrap();
    for z in [0.9, 1.0, 1.1, 1.2] {
        let xs: Vec<String> = (0..16)
            .map(|i| 0.8 + i as f64 * 0.03)
            .filter(|x| sim::scan::camera_forward_ik(&d, Vector3::new(*x, 0.0, z)).is_ok())
            .map(|x| format!("{x:.2}"))
            .collect();
        println!("z {z}: {}", xs.join(" "));
    }
}
