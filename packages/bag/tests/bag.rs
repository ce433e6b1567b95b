//! Writer, reader and repair against each other, on real files.

use std::path::Path;

use bag::{
    BagError, BagReader, BagWriter, Durability, History, Qos, ReadFilter, Reliability, TopicInfo,
    WriterOptions, repair,
};
use interfaces::RosMessage;
use interfaces::rosgraph_msgs::msg::Clock;
use interfaces::sensor_msgs::msg::Image;
use interfaces::std_msgs::msg::String as StringMsg;

fn sensor_qos() -> Vec<Qos> {
    vec![Qos::new(
        Reliability::BestEffort,
        Durability::Volatile,
        History::Unknown,
        0,
    )]
}

fn image(i: u32) -> Vec<u8> {
    let mut img = Image {
        height: 4,
        width: 5,
        encoding: "rgb8".into(),
        step: 15,
        ..Default::default()
    };
    img.header.frame_id = format!("f{i}");
    img.data = (0..60).map(|b| (b as u32 * 7 + i) as u8).collect();
    interfaces::cdr::to_vec(&img).unwrap()
}

fn string(i: u32) -> Vec<u8> {
    interfaces::cdr::to_vec(&StringMsg {
        data: format!("hello {i}"),
    })
    .unwrap()
}

/// Writes images at t = 10, 30, 50 ... and strings at t = 20, 40, ... (ns) in two topics.
fn write_bag(dir: &Path, n: u32, options: &WriterOptions) -> BagWriter {
    let mut w = BagWriter::create(dir, options).unwrap();
    let img = w
        .add_topic(
            TopicInfo::new("/camera/image_raw", Image::TYPE_NAME, sensor_qos()),
            None,
        )
        .unwrap();
    let s = w
        .add_topic(
            TopicInfo::new(
                "/chatter",
                StringMsg::TYPE_NAME,
                vec![Qos::new(
                    Reliability::Reliable,
                    Durability::TransientLocal,
                    History::KeepLast,
                    10,
                )],
            ),
            None,
        )
        .unwrap();
    for i in 0..n {
        let t = 1_000 + 20 * i as u64;
        w.write(img, t + 10, t + 9, &image(i)).unwrap();
        w.write(s, t + 20, t + 19, &string(i)).unwrap();
    }
    w
}

#[test]
fn round_trip_in_time_order_with_metadata() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run1");
    let w = write_bag(&dir, 50, &WriterOptions::default());
    let meta = w.finish().unwrap();
    assert_eq!(meta.message_count, 100);
    assert!(dir.join("metadata.yaml").is_file());
    assert!(dir.join("run1_0.mcap").is_file());
    let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    assert!(yaml.contains("rosbag2_bagfile_information"), "{yaml}");
    assert!(yaml.contains("reliability: best_effort"), "{yaml}");

    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.metadata().message_count, 100);
    assert_eq!(r.metadata().starting_time.nanoseconds_since_epoch, 1_010);
    assert_eq!(
        r.metadata().duration.nanoseconds,
        1_000 + 20 * 49 + 20 - 1_010
    );
    let topic = r.metadata().topic("/camera/image_raw").unwrap();
    assert_eq!(topic.message_count, 50);
    assert_eq!(topic.topic_metadata.offered_qos_profiles, sensor_qos());
    let def = r.definition("sensor_msgs/msg/Image").unwrap();
    assert!(def.contains("MSG: std_msgs/Header"), "{def}");

    let msgs: Vec<_> = r
        .messages(&ReadFilter::default())
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(msgs.len(), 100);
    assert!(msgs.windows(2).all(|w| w[0].log_time <= w[1].log_time));
    for (k, m) in msgs.iter().enumerate() {
        let i = (k / 2) as u32;
        if k % 2 == 0 {
            assert_eq!(&*m.topic, "/camera/image_raw");
            assert_eq!(&*m.type_name, "sensor_msgs/msg/Image");
            assert_eq!(m.data, image(i));
            let img: Image = interfaces::cdr::from_bytes(&m.data).unwrap();
            assert_eq!(img.header.frame_id, format!("f{i}"));
        } else {
            assert_eq!(&*m.topic, "/chatter");
            assert_eq!(m.data, string(i));
            assert_eq!(m.publish_time, m.log_time - 1);
        }
    }

    // A topic filter and a time window.
    let f = ReadFilter {
        topics: Some(vec!["/chatter".into()]),
        start: Some(1_000 + 20 * 10),
        end: Some(1_000 + 20 * 20),
    };
    let n = r.messages(&f).unwrap().count();
    assert_eq!(n, 10);
    let bad = ReadFilter {
        topics: Some(vec!["/nope".into()]),
        ..Default::default()
    };
    match r.messages(&bad) {
        Err(BagError::UnknownTopic(t, known)) => {
            assert_eq!(t, "/nope");
            assert!(known.contains("/chatter"));
        }
        other => panic!("expected UnknownTopic, got {:?}", other.err()),
    }
}

#[test]
fn out_of_order_log_times_come_back_sorted() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("ooo");
    let mut w = BagWriter::create(
        &dir,
        &WriterOptions {
            chunk_size: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let c = w
        .add_topic(TopicInfo::new("/clock", Clock::TYPE_NAME, vec![]), None)
        .unwrap();
    for t in [50u64, 10, 40, 20, 30] {
        let clock = Clock {
            clock: interfaces::builtin_interfaces::msg::Time {
                sec: t as i32,
                nanosec: 0,
            },
        };
        w.write(c, t, t, &interfaces::cdr::to_vec(&clock).unwrap())
            .unwrap();
    }
    w.finish().unwrap();
    let r = BagReader::open(&dir).unwrap();
    let times: Vec<u64> = r
        .messages(&ReadFilter::default())
        .unwrap()
        .map(|m| m.unwrap().log_time)
        .collect();
    assert_eq!(times, vec![10, 20, 30, 40, 50]);
}

#[test]
fn types_and_topics_are_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("types");
    let mut w = BagWriter::create(&dir, &WriterOptions::default()).unwrap();
    match w.add_topic(TopicInfo::new("/x", "their_msgs/msg/Thing", vec![]), None) {
        Err(BagError::UnknownType(t)) => assert_eq!(t, "their_msgs/msg/Thing"),
        other => panic!("expected UnknownType, got {other:?}"),
    }
    // With a definition from elsewhere (a type registry), a foreign type is fine.
    let a = w
        .add_topic(
            TopicInfo::new("/x", "their_msgs/msg/Thing", vec![]),
            Some("int32 a\n"),
        )
        .unwrap();
    let again = w
        .add_topic(TopicInfo::new("/x", "their_msgs/msg/Thing", vec![]), None)
        .unwrap();
    assert_eq!(a, again);
    assert!(matches!(
        w.add_topic(TopicInfo::new("/x", StringMsg::TYPE_NAME, vec![]), None),
        Err(BagError::TypeConflict { .. })
    ));
    w.finish().unwrap();
    assert!(matches!(
        BagWriter::create(&dir, &WriterOptions::default()),
        Err(BagError::Exists(_))
    ));
    let r = BagReader::open(&dir).unwrap();
    assert_eq!(
        r.definition("their_msgs/msg/Thing").as_deref(),
        Some("int32 a\n")
    );
}

#[test]
fn bad_bags_give_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing");
    let e = BagReader::open(&missing).err().unwrap().to_string();
    assert!(e.contains("no such file"), "{e}");

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = BagReader::open(&empty).err().unwrap().to_string();
    assert!(
        e.contains("no metadata.yaml") && e.contains("bag repair"),
        "{e}"
    );
    assert!(matches!(repair(&empty), Err(BagError::Unrecoverable(..))));

    let garbage = tmp.path().join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file at all").unwrap();
    let e = BagReader::open(&garbage).err().unwrap().to_string();
    assert!(e.contains("bad magic"), "{e}");

    let dir = tmp.path().join("bad_yaml");
    write_bag(&dir, 3, &WriterOptions::default())
        .finish()
        .unwrap();
    std::fs::write(
        dir.join("metadata.yaml"),
        "rosbag2_bagfile_information: [1, 2",
    )
    .unwrap();
    let e = BagReader::open(&dir).err().unwrap().to_string();
    assert!(e.contains("metadata.yaml"), "{e}");
    // ... and repair rebuilds it from the (whole) MCAP file.
    let report = repair(&dir).unwrap();
    assert!(report.metadata_rebuilt);
    assert!(report.files.iter().all(|f| f.was_complete));
    assert_eq!(BagReader::open(&dir).unwrap().metadata().message_count, 6);
    // A second repair has nothing to do.
    assert!(repair(&dir).unwrap().nothing_to_do());
}

/// A recorder killed with SIGKILL: no summary, no footer, no metadata.yaml, and a last chunk
/// cut in half. Every finished chunk comes back.
#[test]
fn repair_recovers_every_finished_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    // One message per chunk, so the finished chunks are exactly the messages written
    // before the last flush.
    let options = WriterOptions {
        chunk_size: 1,
        ..Default::default()
    };
    let mut w = write_bag(&dir, 10, &options);
    w.flush().unwrap();
    let file = w.path();
    let whole = std::fs::metadata(&file).unwrap().len();
    let img = w.topic_id("/camera/image_raw").unwrap();
    w.write(img, 5_000, 5_000, &image(99)).unwrap();
    w.write(img, 5_001, 5_001, &image(100)).unwrap();
    w.flush().unwrap();
    let longer = std::fs::metadata(&file).unwrap().len();
    // Killed: nothing else reaches the file.
    std::mem::forget(w);
    assert!(!dir.join("metadata.yaml").exists());
    // The last chunk torn in the middle (the one before it is whole).
    let f = std::fs::OpenOptions::new().write(true).open(&file).unwrap();
    let cut = whole + (longer - whole) * 3 / 4;
    f.set_len(cut).unwrap();
    drop(f);

    let e = BagReader::open(&dir).err().unwrap().to_string();
    assert!(e.contains("bag repair"), "{e}");

    let report = repair(&dir).unwrap();
    assert!(report.metadata_rebuilt);
    let fr = &report.files[0];
    assert!(!fr.was_complete);
    assert_eq!(fr.messages, 21, "{fr:?}");
    assert!(fr.stopped_at.is_some());
    assert!(dir.join("killed_0.mcap.damaged").is_file());

    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.metadata().message_count, 21);
    assert_eq!(
        r.metadata()
            .topic("/camera/image_raw")
            .unwrap()
            .message_count,
        11
    );
    assert_eq!(r.metadata().topic("/chatter").unwrap().message_count, 10);
    let qos = &r
        .metadata()
        .topic("/chatter")
        .unwrap()
        .topic_metadata
        .offered_qos_profiles;
    assert_eq!(qos[0].durability, Durability::TransientLocal);
    let msgs: Vec<_> = r
        .messages(&ReadFilter::default())
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(msgs.len(), 21);
    assert_eq!(msgs.last().unwrap().data, image(99));
    assert_eq!(msgs[0].data, image(0));
    assert_eq!(msgs[1].data, string(0));

    // A second repair leaves the repaired bag as it is.
    assert!(repair(&dir).unwrap().nothing_to_do());
}

#[test]
fn repair_of_a_file_cut_inside_its_header_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("early");
    let mut w = write_bag(&dir, 2, &WriterOptions::default());
    w.flush().unwrap();
    let file = w.path();
    std::mem::forget(w);
    let f = std::fs::OpenOptions::new().write(true).open(&file).unwrap();
    f.set_len(30).unwrap();
    drop(f);
    // Only the magic and part of the header: an empty but valid bag.
    let report = repair(&dir).unwrap();
    assert_eq!(report.files[0].messages, 0);
    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.metadata().message_count, 0);
}
