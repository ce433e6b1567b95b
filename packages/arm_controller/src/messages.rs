//! The arm's state as ROS messages, from the URDF (what robot_state_publisher and
//! joint_state_broadcaster publish).

use interfaces::builtin_interfaces::msg::Time;
use interfaces::sensor_msgs::msg::JointState;
use interfaces::std_msgs::msg::Header;
use interfaces::tf2_msgs::msg::TFMessage;
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3 as V3};
use robot_description::{ARM_JOINTS, RobotDescription, pose_from_urdf};
use transforms::transform_stamped;

/// Every fixed joint of the URDF (`/tf_static`).
pub fn static_transforms(description: &RobotDescription, stamp: &Time) -> TFMessage {
    let transforms = description
        .urdf()
        .joints
        .iter()
        .filter(|j| matches!(j.joint_type, urdf_rs::JointType::Fixed))
        .map(|j| {
            transform_stamped(
                stamp,
                &j.parent.link,
                &j.child.link,
                &pose_from_urdf(&j.origin),
            )
        })
        .collect();
    TFMessage { transforms }
}

/// The five arm joints at `q` (`/tf`).
pub fn arm_transforms(description: &RobotDescription, q: &[f64], stamp: &Time) -> TFMessage {
    let mut transforms = Vec::with_capacity(ARM_JOINTS.len());
    for joint in &description.urdf().joints {
        let Some(i) = ARM_JOINTS.iter().position(|n| *n == joint.name) else {
            continue;
        };
        let Some(&position) = q.get(i) else {
            continue;
        };
        let a = &joint.axis.xyz;
        let axis = Unit::new_normalize(V3::new(a[0], a[1], a[2]));
        let motion = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, position),
        );
        transforms.push(transform_stamped(
            stamp,
            &joint.parent.link,
            &joint.child.link,
            &(pose_from_urdf(&joint.origin) * motion),
        ));
    }
    TFMessage { transforms }
}

/// `/joint_states` for the arm joints.
pub fn joint_state(positions: &[f64], velocities: &[f64], stamp: &Time) -> JointState {
    JointState {
        header: Header {
            stamp: stamp.clone(),
            frame_id: String::new(),
        },
        name: ARM_JOINTS.iter().map(|s| (*s).to_owned()).collect(),
        position: positions.to_vec(),
        velocity: velocities.to_vec(),
        effort: vec![],
    }
}

/// The arm's five joint positions out of a joint state that may list them in any order, among
/// other joints; `None` when one is missing.
pub fn arm_positions(m: &JointState) -> Option<robot_description::ArmJoints> {
    let mut q = [0.0; 5];
    for (i, name) in ARM_JOINTS.iter().enumerate() {
        let k = m.name.iter().position(|n| n == name)?;
        q[i] = *m.position.get(k)?;
    }
    Some(q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arm_positions_are_found_by_name_in_any_order() {
        let mut m = joint_state(&[1.0, 2.0, 3.0, 4.0, 5.0], &[0.0; 5], &Time::default());
        m.name.reverse();
        m.position.reverse();
        m.name.push("gripper".into());
        m.position.push(9.0);
        assert_eq!(arm_positions(&m), Some([1.0, 2.0, 3.0, 4.0, 5.0]));
        m.name.remove(0);
        m.position.remove(0);
        assert_eq!(arm_positions(&m), None);
    }

    #[test]
    fn arm_transforms_chain_to_the_forward_kinematics() {
        let d = RobotDescription::load_default().unwrap();
        let q = [0.3, 0.4, 1.2, -0.2, 0.7];
        let tf = arm_transforms(&d, &q, &Time::default());
        assert_eq!(tf.transforms.len(), 5);
        // Compose arm_base_link → wrist_roll_link from the five transforms and compare.
        let mut pose = Isometry3::identity();
        for t in &tf.transforms {
            let r = &t.transform.rotation;
            let v = &t.transform.translation;
            pose *= Isometry3::from_parts(
                Translation3::new(v.x, v.y, v.z),
                UnitQuaternion::new_normalize(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
            );
        }
        let expected = d
            .transform(&q, "arm_base_link", &d.arm_joints()[4].child_link)
            .unwrap();
        assert!((pose.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(pose.rotation.angle_to(&expected.rotation) < 1e-12);
        let fixed = static_transforms(&d, &Time::default());
        assert!(fixed.transforms.iter().any(|t| t.child_frame_id == "tool0"));
        assert!(
            fixed
                .transforms
                .iter()
                .all(|t| !ARM_JOINTS.contains(&t.child_frame_id.as_str()))
        );
    }
}
