//! Camera placements for data sets: put the D435 at a point, looking straight at the row,
//! through the arm's inverse kinematics (the `kinematics` crate: the stack's one IK).
//!
//! Five joints fix the camera's position (3) and viewing direction (2); the roll about the
//! view axis follows from them, so it is the component left free.

use kinematics::Kinematics;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The optical frame looking along base_link +x (at the row), x right, y down.
pub fn forward_looking(position: Vector3<f64>) -> Isometry3<f64> {
    let columns = Matrix3::from_columns(&[
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(1.0, 0.0, 0.0),
    ]);
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(columns)),
    )
}

/// Joint positions that put the colour optical frame at `position` (base_link) looking along
/// `view` (base_link), within the joint limits; otherwise the reason it cannot
/// ([`kinematics::Error`]: out of reach, a joint limit, no convergence).
pub fn camera_ik(
    kinematics: &Kinematics,
    position: Vector3<f64>,
    view: Vector3<f64>,
) -> Result<[f64; 5], kinematics::Error> {
    kinematics.camera_ik(&position, &view, None)
}

/// [`camera_ik`] looking along base_link +x, at the row.
pub fn camera_forward_ik(
    kinematics: &Kinematics,
    position: Vector3<f64>,
) -> Result<[f64; 5], kinematics::Error> {
    camera_ik(kinematics, position, Vector3::x())
}
