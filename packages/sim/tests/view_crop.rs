//! The accuracy model is served the pixels it was trained on: for the same arm pose, the
//! grid scan's training view (`sim::gridscan::training_view`, what the data set saves) and the
//! servo node's run-time view (the published colour and 16UC1 depth messages, decoded, cropped
//! with camera_info's K and the kinematics' projector offset) are the same bytes.

use camera::{D435_DEPTH_MAX_M, D435_DEPTH_MIN_M, Pixels, decode_image};
use interfaces::std_msgs::msg::Header;
use sim::Sim;
use sim::gridscan::{RHO, training_view};
use sim::world::{BerryClass, WorldParams};

#[test]
fn training_and_run_time_views_are_the_same_pixels_for_the_same_pose() {
    let mut sim = Sim::new(11, &WorldParams::default()).unwrap();
    let kinematics = kinematics::Kinematics::load_default().unwrap();
    let info = sim::intrinsics().camera_info(Header::default());
    let mut compared = 0;
    for berry in sim.world.berries.clone() {
        if berry.class == BerryClass::Affected || compared == 3 {
            continue;
        }
        let Some(q) = sim.facing(berry.widest_centre(), RHO) else {
            continue;
        };
        // Off the widest region too: the data set's other grid positions.
        for (dx, dy) in [(0.0, 0.0), (0.006, -0.004)] {
            let Ok(q) = kinematics.displace_camera(&q, dx, dy) else {
                continue;
            };
            sim.set_arm_positions(&q);
            let frame = sim.render().unwrap();
            let (train_rgb, train_depth) = training_view(&sim, &frame).unwrap();

            let (w, h) = (frame.width as u32, frame.height as u32);
            let colour_msg =
                camera::rgb8_image(Header::default(), w, h, frame.rgb.clone()).unwrap();
            let depth_msg = camera::depth_16uc1_mm(
                Header::default(),
                w,
                h,
                &frame.depth,
                D435_DEPTH_MIN_M,
                D435_DEPTH_MAX_M,
            )
            .unwrap();
            let colour = decode_image(&colour_msg).unwrap();
            let depth = decode_image(&depth_msg).unwrap();
            let (Pixels::Rgb8(rgb), Pixels::DepthM(depth_m)) = (colour.pixels, depth.pixels) else {
                panic!("decoded encodings");
            };
            let served = servoing::frame_view(
                &rgb,
                Some(&depth_m),
                (w, h),
                (info.k[2], info.k[5], info.k[4]),
                kinematics.projector_below_camera(),
                servoing::RHO,
            )
            .unwrap();
            assert_eq!(served.side, train_rgb.width());
            assert!(
                served.rgb == train_rgb.as_raw().as_slice(),
                "berry {}: colour crops differ",
                berry.id
            );
            assert!(
                served.depth_mm.as_deref() == Some(train_depth.as_raw().as_slice()),
                "berry {}: depth crops differ",
                berry.id
            );
            // The crop sees the berry (not an empty or all-background patch).
            assert!(served.depth_mm.unwrap().iter().any(|&mm| mm > 0));
        }
        compared += 1;
    }
    assert_eq!(compared, 3, "three reachable berries compared");
}
