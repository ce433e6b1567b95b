"""The row inspection through the ROS graph, driven from an independent Cyclone DDS peer
(tests/interop/rospeer.py, hand-written types in row_types.py): the launcher starts the sim with
a short seeded row, the perception and servo stack, base_driver (NavigateToPose on /odom and
/cmd_vel) and row_inspector; the peer sends `/inspect_row` goals as `ros2 action send_goal`
would and checks the result, the feedback, the latched berry map and the report; a zero-length
row is refused with its reason; a cancel stops the row, and stops the driving base within 0.5 s.

    cargo build -p launch -p sim_node -p detector -p widest_region -p servo -p base_driver \
        -p row_inspector && .venv/bin/python -m pytest tests/sim/test_row_inspection.py -v

Environment:
  LAUNCH_BIN          the launcher (default target/debug/launch; the nodes beside it)
  ROW_REQUIRE_NODES   1 = fail instead of skip when a binary is missing
  ROW_DOMAIN_ID       fixed ROS_DOMAIN_ID (default: random 101..199, tests/sim's range: its modules run
                      one after another, each stopping its nodes first)
"""

import math
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "interop"))

import row_types as RT  # noqa: E402  (registers the InspectRow types)
import ros2_types as T  # noqa: E402
import rospeer as R  # noqa: E402

LAUNCH = Path(os.environ.get("LAUNCH_BIN", REPO / "target" / "debug" / "launch"))
NODES = ["sim_node", "detector", "widest_region", "servo", "base_driver", "row_inspector"]
# Two plants 0.3 m apart about x = 0; the fruit line at y = -0.16 (sim::world).
ROW_START = T.Point(x=-0.3, y=-0.16, z=0.0)
ROW_END = T.Point(x=0.3, y=-0.16, z=0.0)
SUCCEEDED, CANCELED, ABORTED = 4, 5, 6

missing = [n for n in NODES if not (LAUNCH.parent / n).is_file()] + ([] if LAUNCH.is_file() else ["launch"])
if missing:
    msg = f"not built: {missing} (cargo build -p launch -p {' -p '.join(NODES)})"
    if os.environ.get("ROW_REQUIRE_NODES") == "1":
        raise RuntimeError(msg)
    pytest.skip(msg, allow_module_level=True)


def launch_file(report_dir: Path) -> str:
    return f"""shutdown_timeout: 15
env: {{RUST_LOG: "info,rustdds=error,k=warn"}}
nodes:
  - package: sim_node
    name: sim
    parameters: {{seed: 7, plants_per_row: 2, rate_factor: 1.0, camera_rate_hz: 10.0}}
  - package: detector
    name: detector
    parameters: {{model: models/detector/strawberry_rgbd.onnx, confidence: 0.5}}
  - package: widest_region
    name: widest_region
    parameters: {{method: regressor, model: models/widest_region/widest_region.onnx}}
  - package: servo
    name: servo
    parameters: {{model_path: models/accuracy/accuracy_v2.onnx}}
  - package: base_driver
    name: base_driver
  - package: row_inspector
    name: row_inspector
    parameters: {{report_dir: {report_dir}}}
"""


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("row")
    domain = int(os.environ.get("ROW_DOMAIN_ID") or R.random_domain_id(101, 199))
    (tmp / "row.launch.yaml").write_text(launch_file(tmp / "report"))
    log = tmp / "launch.log"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    with open(log, "wb") as logf:
        proc = subprocess.Popen([str(LAUNCH), str(tmp / "row.launch.yaml")], cwd=REPO, stdout=logf,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
    peer = R.Peer(domain_id=domain, node_name="row_test_peer")
    client = peer.action_client("/inspect_row", RT.InspectRow_Goal)

    def context():
        text = log.read_text(errors="replace").splitlines()
        return "\n--- launch log (last 40 lines) ---\n" + "\n".join(text[-40:])

    if not client.wait_for_server(180.0):
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        peer.close()
        pytest.fail(f"/inspect_row not served after 180 s: {client.server_state()}{context()}")
    yield peer, client, tmp, context
    peer.close()
    proc.send_signal(signal.SIGINT)
    try:
        rc = proc.wait(40)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
    assert rc == 0, f"the launcher exited with {rc}{context()}"


def goal(**kw):
    g = RT.InspectRow_Goal(frame_id="odom", start=ROW_START, end=ROW_END, method=3)
    for k, v in kw.items():
        setattr(g, k, v)
    return g


def test_a_short_row_is_inspected_through_the_graph(stack):
    peer, client, tmp, context = stack
    berry_map = peer.subscribe("/row/berry_map", RT.BerryMap, R.make_qos(reliable=True, transient_local=True, depth=1))
    out = client.send_goal(goal(max_berries=2), timeout=420.0)
    assert out.accepted, context()
    r = out.result
    assert out.status == SUCCEEDED, f"status {out.status}: {r.message}{context()}"
    assert r.inspected == 2, f"{r.message}{context()}"
    assert r.stops >= 1
    read = [b for b in r.berries if b.state == RT.MappedBerry.STATE_INSPECTED]
    assert len(read) == 2
    for b in read:
        assert 0.0 <= b.accuracy <= 1.0 and b.stop >= 0
        assert b.class_id in (0, 1)
        # Berries hang over the gutter's aisle side, 1.1-1.35 m up, within the row.
        assert -0.45 <= b.position.x <= 0.45 and -0.3 <= b.position.y <= 0.0, b.position
        assert 1.0 <= b.position.z <= 1.4, b.position
    assert len({b.id for b in r.berries}) == len(r.berries), "one id per berry"
    phases = {f.phase for f in out.feedback}
    assert {"navigate", "survey", "inspect"} <= phases, phases
    assert all(f.stop_count == r.stops for f in out.feedback)
    # The latched map (odom) has the result's berries.
    maps = berry_map.wait(1, 10.0, what="/row/berry_map")
    latest = maps[-1]
    assert latest.header.frame_id == "odom"
    assert sorted(b.id for b in latest.berries) == sorted(b.id for b in r.berries)
    # The grower's report.
    report = Path(r.report_path)
    assert report.is_file(), r.report_path
    html = report.read_text()
    for part in ('id="summary"', 'id="berries"', 'id="stops"', "<svg"):
        assert part in html
    assert (report.parent / "row_report.csv").read_text().count("\n") == len(r.berries) + 1


def test_a_zero_length_row_is_refused_with_its_reason(stack):
    _, client, _, context = stack
    out = client.send_goal(goal(end=ROW_START), timeout=60.0)
    assert out.accepted
    assert out.status == ABORTED, f"status {out.status}: {out.result.message}{context()}"
    assert "length" in out.result.message, out.result.message


def test_a_cancel_stops_the_row(stack):
    peer, client, _, context = stack
    gid = uuid.uuid4().bytes
    sent = {"at": None}

    def on_feedback(f):
        # Cancel once the row is inspecting its first berry.
        if sent["at"] is None and f.phase in ("survey", "inspect"):
            client.cancel_client.send(T.CancelGoal_Request(goal_info=T.GoalInfo(goal_id=T.UUID(uuid=gid))))
            sent["at"] = time.monotonic()

    out = client.send_goal(goal(), timeout=240.0, feedback_cb=on_feedback, goal_id=gid)
    assert out.accepted and sent["at"] is not None, context()
    assert out.status == CANCELED, f"status {out.status}: {out.result.message}{context()}"
    took = time.monotonic() - sent["at"]
    # The running look or inspection is cut short: well under a berry's time.
    assert took < 15.0, f"the row took {took:.1f} s to stop after the cancel"


def test_a_cancel_while_driving_stops_the_base_within_half_a_second(stack):
    """The issue's bound: cancelling InspectRow while the base drives brings it to rest within
    0.5 s of the robot's clock (the /odom stamps: sim time, so a loaded machine does not count)."""
    peer, client, _, context = stack
    odom = peer.subscribe("/odom", RT.Odometry)
    gid = uuid.uuid4().bytes
    state = {"phase": None, "cancel": None, "speed": None, "rest": None}
    done = threading.Event()

    def stamp(o):
        return o.header.stamp.sec + o.header.stamp.nanosec * 1e-9

    def watch():
        # Cancel at the first /odom sample of a navigate phase faster than 0.3 m/s.
        while not done.is_set():
            for o in odom.take():
                v = math.hypot(o.twist.twist.linear.x, o.twist.twist.linear.y)
                if state["cancel"] is None:
                    if state["phase"] == "navigate" and v > 0.3:
                        client.cancel_client.send(
                            T.CancelGoal_Request(goal_info=T.GoalInfo(goal_id=T.UUID(uuid=gid))))
                        state["cancel"], state["speed"] = stamp(o), v
                elif state["rest"] is None and v < 0.01:
                    state["rest"] = stamp(o)
            time.sleep(0.005)

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        out = client.send_goal(goal(), timeout=300.0, goal_id=gid,
                               feedback_cb=lambda f: state.__setitem__("phase", f.phase))
        until = time.monotonic() + 5.0
        while state["cancel"] is not None and state["rest"] is None and time.monotonic() < until:
            time.sleep(0.05)
    finally:
        done.set()
        watcher.join(5.0)
    assert state["cancel"] is not None, f"the base never drove faster than 0.3 m/s: {out.status}{context()}"
    assert out.status == CANCELED, f"status {out.status}: {out.result.message}{context()}"
    assert state["rest"] is not None, f"the base did not stop after the cancel{context()}"
    took = state["rest"] - state["cancel"]
    print(f"cancelled at {state['speed']:.2f} m/s: at rest {took:.3f} s (sim) later")
    assert took <= 0.5, f"the base took {took:.2f} s (sim) to stop from {state['speed']:.2f} m/s"
