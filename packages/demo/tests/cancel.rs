//! The `inspect` client on Ctrl-C, 20 times in a row: each time it asks the server to cancel,
//! waits for the answer, and exits non-zero saying the goal was cancelled; the server sees
//! every cancel and no goal is left running. The server here is a stand-in `/inspect` that
//! accepts goals and runs them until canceled (the servo's cancel path has its own tests).

use std::collections::BTreeSet;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use interfaces::strawberry_interfaces::action::{Inspect, Inspect_Result};
use node_runtime::{ActionEvent, ActionServer, GoalId, NoParams, Node};

const TRIES: usize = 20;

fn domain() -> u16 {
    // A domain no other process on the machine holds; the test binaries' ranges do not overlap
    // either: arm_driver 110-139, servo 140-169, node_runtime 170-209, demo 210-229.
    node_runtime::domain_lease::process_domain(210..=229)
}

struct Server {
    node: Node<NoParams>,
    action: ActionServer<Inspect>,
    running: BTreeSet<GoalId>,
    canceled: BTreeSet<GoalId>,
}

impl Server {
    fn serve(&mut self) {
        for event in self.action.poll(self.node.now()) {
            match event {
                ActionEvent::Goal { id, .. } => {
                    self.action.accept(&id, self.node.now()).unwrap();
                    self.running.insert(id);
                }
                ActionEvent::Cancel { id } => {
                    let result = Inspect_Result {
                        message: "canceled by the client".into(),
                        ..Default::default()
                    };
                    self.action.canceled(&id, result).unwrap();
                    self.running.remove(&id);
                    self.canceled.insert(id);
                }
            }
        }
    }
}

#[test]
fn ctrl_c_cancels_the_goal_twenty_times_out_of_twenty() {
    let mut node =
        Node::<NoParams>::in_domain("inspect_server", Vec::<String>::new(), domain()).unwrap();
    let action = node.action_server::<Inspect>("/inspect").unwrap();
    let mut server = Server {
        node,
        action,
        running: BTreeSet::new(),
        canceled: BTreeSet::new(),
    };
    for attempt in 1..=TRIES {
        let mut client = Command::new(env!("CARGO_BIN_EXE_inspect"))
            .args([
                "--method",
                "pbvs",
                "--out",
                std::env::temp_dir().to_str().unwrap(),
            ])
            .env("ROS_DOMAIN_ID", domain().to_string())
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("inspect starts");
        // Interrupt once the goal runs on the server.
        let started = Instant::now();
        while server.running.is_empty() {
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "attempt {attempt}: no goal within 30 s"
            );
            server.serve();
            std::thread::sleep(Duration::from_millis(5));
        }
        let interrupted = Command::new("kill")
            .args(["-INT", &client.id().to_string()])
            .status()
            .unwrap();
        assert!(interrupted.success());
        let status = loop {
            server.serve();
            if let Some(status) = client.try_wait().unwrap() {
                break status;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "attempt {attempt}: the client still runs"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        let output = client.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            !status.success(),
            "attempt {attempt}: exit {status}; {stderr}"
        );
        assert!(
            stderr.contains("interrupted") && stderr.contains("cancelled"),
            "attempt {attempt}: {stderr}"
        );
        assert!(
            server.running.is_empty(),
            "attempt {attempt}: a goal still runs"
        );
        assert_eq!(
            server.canceled.len(),
            attempt,
            "attempt {attempt}: cancels seen"
        );
    }
}
