//! `bag info` (the layout of `ros2 bag info`) and `bag repair`.

use std::path::Path;

use anyhow::Context as _;
use bag::BagReader;

macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

fn human_size(bytes: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", units[u])
}

/// `YYYY-MM-DD HH:MM:SS.mmm` UTC from ns since the epoch (civil-from-days, H. Hinnant).
fn utc(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    let ms = (ns / 1_000_000) % 1000;
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}.{ms:03} UTC",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

pub fn run(path: &Path) -> anyhow::Result<()> {
    let reader =
        BagReader::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = String::new();
    let m = reader.metadata();
    let files = reader.files();
    let size: u64 = files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let names: Vec<String> = files
        .iter()
        .map(|f| {
            f.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let start = m.starting_time.nanoseconds_since_epoch;
    let end = start + m.duration.nanoseconds;
    let (compressed, uncompressed, chunks) = reader.chunk_sizes();
    outln!(
        out,
        "Files:             {}",
        names.join("\n                   ")
    );
    outln!(out, "Bag size:          {}", human_size(size));
    outln!(out, "Storage id:        {}", m.storage_identifier);
    outln!(out, "ROS Distro:        {}", m.ros_distro);
    outln!(
        out,
        "Duration:          {:.9}s",
        m.duration.nanoseconds as f64 / 1e9
    );
    outln!(
        out,
        "Start:             {} ({}.{:09})",
        utc(start),
        start / 1_000_000_000,
        start % 1_000_000_000
    );
    outln!(
        out,
        "End:               {} ({}.{:09})",
        utc(end),
        end / 1_000_000_000,
        end % 1_000_000_000
    );
    outln!(out, "Messages:          {}", m.message_count);
    outln!(
        out,
        "Chunks:            {chunks} ({} stored, {} uncompressed)",
        human_size(compressed),
        human_size(uncompressed)
    );
    let width = m
        .topics_with_message_count
        .iter()
        .map(|t| t.topic_metadata.name.len())
        .max()
        .unwrap_or(0);
    let mut topics: Vec<_> = m.topics_with_message_count.iter().collect();
    topics.sort_by(|a, b| a.topic_metadata.name.cmp(&b.topic_metadata.name));
    for (i, t) in topics.into_iter().enumerate() {
        let tm = &t.topic_metadata;
        let qos = tm
            .offered_qos_profiles
            .first()
            .map(|q| {
                format!(
                    " | QoS: {}, {}",
                    q.reliability.as_str(),
                    q.durability.as_str()
                )
            })
            .unwrap_or_default();
        outln!(
            out,
            "{}Topic: {:width$} | Type: {} | Count: {} | Serialization Format: {}{qos}",
            if i == 0 {
                "Topic information: "
            } else {
                "                   "
            },
            tm.name,
            tm.type_name,
            t.message_count,
            tm.serialization_format,
        );
    }
    if m.topics_with_message_count.is_empty() {
        outln!(out, "Topic information:");
    }
    // A closed pipe (`bag info | head`) is not an error worth a panic.
    let _ = std::io::Write::write_all(&mut std::io::stdout(), out.as_bytes());
    Ok(())
}

pub fn repair(path: &Path) -> anyhow::Result<()> {
    let report = bag::repair(path).with_context(|| format!("cannot repair {}", path.display()))?;
    if report.nothing_to_do() {
        println!("{}: the bag is whole; nothing to repair", path.display());
        return Ok(());
    }
    for f in &report.files {
        if f.was_complete {
            println!("{}: whole ({} messages)", f.file, f.messages);
        } else {
            println!(
                "{}: recovered {} messages from its finished chunks{}{}",
                f.file,
                f.messages,
                f.stopped_at
                    .as_ref()
                    .map(|s| format!("; the rest was unreadable ({s})"))
                    .unwrap_or_default(),
                f.backup
                    .as_ref()
                    .map(|b| format!("; the damaged original is kept as {b}"))
                    .unwrap_or_default()
            );
        }
    }
    if report.metadata_rebuilt {
        println!(
            "metadata.yaml rebuilt: {} messages on {} topics",
            report.metadata.message_count,
            report.metadata.topics_with_message_count.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_sizes() {
        assert_eq!(utc(0), "1970-01-01 00:00:00.000 UTC");
        assert_eq!(
            utc(1_765_644_001_123_000_000),
            "2025-12-13 16:40:01.123 UTC"
        );
        assert_eq!(human_size(512), "512.0 B");
        assert_eq!(human_size(3 * 1024 * 1024), "3.0 MiB");
    }
}
