//! Publishes `Sample::sample(v)` of every generated type (typed ros2-client publishers, not
//! raw bytes) on `/samples/<pkg>/<kind>/<Type>`, for the bag tests in tests/bag/: a
//! recorder must bring every type back byte for byte.
//!
//! `publish_samples [--variants N] [--period-ms MS] [--repeat R] [--ros-args ...]`: each
//! round publishes variants 0..N of every type; R rounds (0 = until SIGINT).

use std::time::Duration;

use interfaces::{RosMessage, Sample, TypeVisitor};
use node_runtime::{NoParams, Node, Publisher, QosClass};

trait Round {
    fn publish(&self, variants: u32) -> usize;
}

struct Typed<T: RosMessage + Sample>(Publisher<T>);

impl<T: RosMessage + Sample> Round for Typed<T> {
    fn publish(&self, variants: u32) -> usize {
        (0..variants)
            .filter(|&v| self.0.publish(T::sample(v)).is_ok())
            .count()
    }
}

struct Make<'a> {
    node: &'a mut Node<NoParams>,
    pubs: Vec<Box<dyn Round>>,
}

impl TypeVisitor for Make<'_> {
    fn visit<T: RosMessage + Sample>(&mut self) {
        let topic = format!("/samples/{}", T::TYPE_NAME);
        let p = self
            .node
            .publisher::<T>(&topic, QosClass::Reliable)
            .unwrap_or_else(|e| panic!("{topic}: {e}"));
        self.pubs.push(Box::new(Typed(p)));
    }
}

fn main() -> anyhow::Result<()> {
    let mut node = Node::<NoParams>::init("publish_samples")?;
    let mut variants = 3u32;
    let mut period = Duration::from_millis(500);
    let mut repeat = 0u32;
    let mut args = node.args().to_vec().into_iter();
    while let Some(a) = args.next() {
        let mut v = || {
            args.next()
                .ok_or_else(|| anyhow::anyhow!("{a} needs a value"))
        };
        match a.as_str() {
            "--variants" => variants = v()?.parse()?,
            "--period-ms" => period = Duration::from_millis(v()?.parse()?),
            "--repeat" => repeat = v()?.parse()?,
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    let mut make = Make {
        node: &mut node,
        pubs: Vec::new(),
    };
    interfaces::visit_all_types(&mut make);
    let pubs = make.pubs;
    eprintln!("publish_samples: {} topics", pubs.len());
    let mut round = 0;
    let mut last = std::time::Instant::now();
    while node.ok() && (repeat == 0 || round < repeat) {
        let n: usize = pubs.iter().map(|p| p.publish(variants)).sum();
        round += 1;
        eprintln!("publish_samples: round {round}: {n} messages");
        node_runtime::rate_sleep(&mut last, period);
    }
    Ok(())
}
