//! FK against the URDF (robot_description's own tree walk), IK round trips over a sampled
//! workspace, and every unreachable-goal reason.

use kinematics::{Approach, Error, InspectionGoal, Kinematics, RHO, Tip};
use nalgebra::Vector3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use robot_description::{ArmJoints, frames};

fn kin() -> Kinematics {
    Kinematics::load_default().expect("the repository's URDF loads")
}

fn random_q(kin: &Kinematics, rng: &mut StdRng) -> ArmJoints {
    let (lower, upper) = kin.limits();
    std::array::from_fn(|i| rng.random_range(lower[i]..upper[i]))
}

/// Joints that leave the head looking roughly forward and level-ish: where berries are.
fn forward_q(kin: &Kinematics, rng: &mut StdRng) -> ArmJoints {
    loop {
        let mut q = random_q(kin, rng);
        q[0] = rng.random_range(-0.6..0.6);
        q[4] = rng.random_range(-0.3..0.3);
        let pitch = q[1] + q[2] + q[3];
        if (pitch - std::f64::consts::FRAC_PI_2).abs() < 0.5 {
            return q;
        }
    }
}

#[test]
fn k_chain_forward_kinematics_matches_the_urdf_tree() {
    let kin = kin();
    let d = kin.description().clone();
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..200 {
        let q = random_q(&kin, &mut rng);
        for (tip, frame) in [
            (Tip::Camera, frames::CAMERA_COLOR_OPTICAL_FRAME),
            (Tip::SpectrometerFront, frames::SPECTROMETER_OPTICAL_FRAME),
            (Tip::Tool0, frames::TOOL0),
        ] {
            let ours = kin.forward(&q, tip);
            let urdf = d.forward(&q, frame).unwrap();
            assert!(
                (ours.translation.vector - urdf.translation.vector).norm() < 1e-9,
                "{frame} at {q:?}"
            );
            assert!(
                ours.rotation.angle_to(&urdf.rotation) < 1e-9,
                "{frame} at {q:?}"
            );
        }
    }
}

#[test]
fn geometry_comes_from_the_urdf() {
    let g = *kin().geometry();
    // urdf/README.md: J1 axis at (0.55, 0) in base_link, shoulder 0.30 above the 0.60 mount,
    // upper arm 250 mm, forearm 160 mm.
    assert!((g.waist_xy[0] - 0.55).abs() < 1e-12 && g.waist_xy[1].abs() < 1e-12);
    assert!((g.shoulder - Vector3::new(0.55, 0.0, 0.90)).norm() < 1e-12);
    assert!((g.upper_arm - 0.25).abs() < 1e-12 && (g.forearm - 0.16).abs() < 1e-12);
}

#[test]
fn inspection_round_trip_over_the_workspace() {
    let kin = kin();
    let mut rng = StdRng::seed_from_u64(2);
    let (lower, upper) = kin.limits();
    let n = 300;
    let mut solved = 0;
    for _ in 0..n {
        // A reachable goal: where some joints put the inspection point.
        let q0 = forward_q(&kin, &mut rng);
        let front = kin.forward(&q0, Tip::SpectrometerFront);
        let axis = front.rotation * Vector3::z();
        let point = front.translation.vector + axis * 0.20;
        let goal = InspectionGoal::new(point, Approach::Along(axis));
        let q = match kin.inspection_ik(&goal, None) {
            Ok(q) => q,
            Err(e) => panic!("reachable goal from {q0:?} refused: {e}"),
        };
        solved += 1;
        for i in 0..5 {
            assert!(q[i] >= lower[i] && q[i] <= upper[i], "limits at {q:?}");
        }
        let offset = kin.inspection_offset(&q, &point);
        assert!(offset.distance_error.abs() < 1e-3, "{offset:?}");
        assert!(offset.lateral < 1e-3, "{offset:?}");
        let got = kin.forward(&q, Tip::SpectrometerFront);
        let got_axis = got.rotation * Vector3::z();
        assert!(got_axis.angle(&axis) < 0.1f64.to_radians());
        // Roll: strip of light level (optical x horizontal), camera above the axis.
        let x = got.rotation * Vector3::x();
        assert!(x.z.abs() < 1e-3, "strip not level: {x:?}");
        let camera = kin.camera_pose(&q).translation.vector;
        let up = Vector3::z() - axis * axis.z;
        assert!(
            (camera - got.translation.vector).dot(&up) > 0.0,
            "camera below the axis"
        );
        // The camera sits ρ = 28 cm from the point along the axis.
        let along = (point - camera).dot(&axis);
        assert!(
            (along - RHO).abs() < 1e-3,
            "camera {along} m along the axis"
        );
    }
    assert_eq!(solved, n);
}

#[test]
fn horizontal_approach_faces_the_berry_from_the_aisle() {
    let kin = kin();
    let mut reached = 0;
    for (x, y, z) in [
        (1.25, 0.0, 0.95),
        (1.28, 0.12, 0.9),
        (1.3, -0.15, 1.0),
        (1.22, 0.2, 0.85),
    ] {
        let point = Vector3::new(x, y, z);
        let q = kin
            .inspection_ik(&InspectionGoal::new(point, Approach::Horizontal), None)
            .unwrap_or_else(|e| panic!("{point:?}: {e}"));
        let front = kin.forward(&q, Tip::SpectrometerFront);
        let axis = front.rotation * Vector3::z();
        assert!(axis.z.abs() < 2e-3, "not level: {axis:?}");
        let offset = kin.inspection_offset(&q, &point);
        assert!(offset.distance_error.abs() < 1e-3 && offset.lateral < 1e-3);
        reached += 1;
    }
    assert_eq!(reached, 4);
}

#[test]
fn camera_round_trip_over_the_workspace() {
    let kin = kin();
    let mut rng = StdRng::seed_from_u64(3);
    let n = 300;
    for _ in 0..n {
        let q0 = forward_q(&kin, &mut rng);
        let pose = kin.camera_pose(&q0);
        let view = pose.rotation * Vector3::z();
        let q = kin
            .camera_ik(&pose.translation.vector, &view, None)
            .unwrap_or_else(|e| panic!("reachable camera pose from {q0:?} refused: {e}"));
        let got = kin.camera_pose(&q);
        assert!((got.translation.vector - pose.translation.vector).norm() < 1e-3);
        assert!((got.rotation * Vector3::z()).angle(&view) < 0.1f64.to_radians());
        kin.description().check_limits(&q).unwrap();
    }
}

#[test]
fn image_plane_displacements_keep_the_view() {
    let kin = kin();
    let q0 = kin
        .inspection_ik(
            &InspectionGoal::new(Vector3::new(1.27, 0.05, 0.95), Approach::Horizontal),
            None,
        )
        .unwrap();
    let before = kin.camera_pose(&q0);
    // GBS's extremes: ±3.2 cm in x, ±3.9 cm in z.
    for (right, up) in [
        (0.032, 0.0),
        (-0.032, 0.0),
        (0.0, 0.039),
        (0.0, -0.039),
        (0.02, -0.03),
    ] {
        let q = kin.displace_camera(&q0, right, up).unwrap();
        let after = kin.camera_pose(&q);
        let moved =
            before.rotation.inverse() * (after.translation.vector - before.translation.vector);
        assert!(
            (moved - Vector3::new(right, -up, 0.0)).norm() < 1e-3,
            "{moved:?}"
        );
        let view = before.rotation * Vector3::z();
        assert!((after.rotation * Vector3::z()).angle(&view) < 0.1f64.to_radians());
    }
    assert!(matches!(
        kin.displace_camera(&q0, f64::NAN, 0.0),
        Err(Error::InvalidGoal(_))
    ));
}

#[test]
fn unreachable_goals_say_why() {
    let kin = kin();
    // 1.6 m in front: the wrist would be ~0.8 m from the shoulder (the arm reaches 0.41 m).
    let far = kin.inspection_ik(
        &InspectionGoal::new(Vector3::new(1.6, 0.0, 0.95), Approach::Horizontal),
        None,
    );
    assert!(matches!(far, Err(Error::OutOfReach { .. })), "{far:?}");
    let far_camera = kin.camera_ik(&Vector3::new(1.6, 0.0, 0.95), &Vector3::x(), None);
    assert!(
        matches!(far_camera, Err(Error::OutOfReach { .. })),
        "{far_camera:?}"
    );
    // Looking along +x at a point 20 cm to the side: the axis misses the waist's plane.
    let side = kin.inspection_ik(
        &InspectionGoal::new(Vector3::new(1.05, 0.2, 0.95), Approach::Along(Vector3::x())),
        None,
    );
    match side {
        Err(Error::OutsideArmPlane { offset }) => assert!((offset - 0.2).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
    // Straight behind the waist: the pose exists for the links, but only with j1 at 180°
    // (limit ±150°) or with the arm folded back beyond j2/j3's limits.
    let behind = kin.inspection_ik(
        &InspectionGoal::new(Vector3::new(0.05, 0.0, 0.95), Approach::Horizontal),
        None,
    );
    assert!(
        matches!(behind, Err(Error::JointLimit { .. })),
        "{behind:?}"
    );
    let bad = kin.inspection_ik(
        &InspectionGoal::new(Vector3::new(f64::NAN, 0.0, 0.95), Approach::Horizontal),
        None,
    );
    assert!(matches!(bad, Err(Error::InvalidGoal(_))));
    let zero = kin.camera_ik(&Vector3::new(1.0, 0.0, 1.0), &Vector3::zeros(), None);
    assert!(matches!(zero, Err(Error::InvalidGoal(_))));
}

#[test]
fn errors_carry_a_reason_and_a_message() {
    let e = Error::JointLimit {
        joint: "j1".into(),
        value: 3.0,
        lower: -2.6,
        upper: 2.6,
    };
    assert_eq!(e.reason(), "joint_limit");
    assert!(e.to_string().contains("j1"));
}

#[test]
fn facing_puts_the_strip_level_with_the_target_at_rho() {
    let kin = kin();
    let d = kin.description().clone();
    let target = Vector3::new(1.3, 0.1, 0.95);
    let q = kin.facing(&target, RHO, None).unwrap();
    let projector = d.forward(&q, frames::PROJECTOR_FRAME).unwrap();
    let axis = projector.rotation * Vector3::z();
    assert!(axis.z.abs() < 2e-3, "not level: {axis:?}");
    // The projector's axis passes through the target's height, ρ − 8 cm in front.
    let local = projector.inverse_transform_point(&target.into());
    assert!(local.x.abs() < 1e-3 && local.y.abs() < 1e-3, "{local:?}");
    assert!((local.z - (RHO - 0.08)).abs() < 1e-3, "{local:?}");
    assert!(matches!(
        kin.facing(&target, -0.1, None),
        Err(Error::InvalidGoal(_))
    ));
}
