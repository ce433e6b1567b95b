"""The launcher (`launch`, packages/launch) from outside: output prefixed with node names,
SIGINT / SIGTERM forwarded and a clean exit, SIGKILL for a node that ignores them, a non-zero
exit naming a node that dies, clear errors for bad launch files, and config/sim.launch.yaml
starting and stopping the simulator.

    cargo build -p launch && .venv/bin/python -m pytest tests/launch -v

Environment: LAUNCH_BIN (default target/debug/launch), LAUNCH_REQUIRE=1 to fail instead of
skipping when it is missing; the sim test needs target/debug/sim_node (SIM_NODE).
"""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH = Path(os.environ.get("LAUNCH_BIN", REPO / "target" / "debug" / "launch"))
SIM_NODE = Path(os.environ.get("SIM_NODE", REPO / "target" / "debug" / "sim_node"))
PY = sys.executable

if not LAUNCH.is_file():
    msg = f"{LAUNCH} not built (cargo build -p launch)"
    if os.environ.get("LAUNCH_REQUIRE") == "1":
        raise RuntimeError(msg)
    pytest.skip(msg, allow_module_level=True)

# A "node": prints its arguments, says which signal stopped it, exits 0 on SIGINT/SIGTERM.
POLITE = """
import signal, sys, time
def stop(sig, _):
    print(f"got {sig}", flush=True)
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
signal.signal(signal.SIGTERM, stop)
print("hello", " ".join(sys.argv[1:]), flush=True)
print("to stderr", file=sys.stderr, flush=True)
while True:
    time.sleep(0.05)
"""
DIES = """
import sys, time
print("up", flush=True)
time.sleep(float(sys.argv[1]))
print("dying", file=sys.stderr, flush=True)
sys.exit(int(sys.argv[2]))
"""
SUICIDE = """
import os, signal, time
time.sleep(0.8)
os.kill(os.getpid(), signal.SIGKILL)
"""
STUBBORN = """
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("ignoring", flush=True)
while True:
    time.sleep(0.05)
"""


def write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def node(name: str, script: Path, *args, **extra) -> str:
    lines = [f"  - executable: {PY}", f"    name: {name}",
             f"    args: [{', '.join(repr(str(a)) for a in [script, *args])}]"]
    for k, v in extra.items():
        lines.append(f"    {k}: {v}")
    return "\n".join(lines)


def launch_file(tmp: Path, *nodes: str, timeout: float = 5.0) -> Path:
    return write(tmp, "test.launch.yaml", f"shutdown_timeout: {timeout}\nnodes:\n" + "\n".join(nodes) + "\n")


def start(path: Path, *args):
    return subprocess.Popen([str(LAUNCH), str(path), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, ROS_DOMAIN_ID=str(random.randint(150, 199))))


def wait_output(proc, timeout=20.0):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"launch did not finish in {timeout} s:\n{out}\n{err}")
    return out, err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown_forwards_the_signal(tmp_path, sig):
    polite = write(tmp_path, "polite.py", POLITE)
    f = launch_file(tmp_path, node("alpha", polite, "--x", namespace="/ns", parameters="{rate: 2.5}"),
                    node("beta", polite))
    proc = start(f)
    time.sleep(2.0)
    assert proc.poll() is None
    proc.send_signal(sig)
    out, err = wait_output(proc)
    assert proc.returncode == 0, out + err
    assert "[alpha] hello --x --ros-args -r __node:=alpha -r __ns:=/ns -p rate:=2.5" in out, out
    assert "[beta] hello --ros-args -r __node:=beta" in out, out
    assert "[alpha] to stderr" in err and "[beta] to stderr" in err, err
    assert f"[alpha] got {int(sig)}" in out and f"[beta] got {int(sig)}" in out, out
    assert "all nodes stopped cleanly" in err, err


def test_a_dying_node_fails_the_launch(tmp_path):
    polite = write(tmp_path, "polite.py", POLITE)
    dies = write(tmp_path, "dies.py", DIES)
    f = launch_file(tmp_path, node("survivor", polite), node("dier", dies, 1.0, 3))
    proc = start(f)
    out, err = wait_output(proc)
    assert proc.returncode == 1, out + err
    assert "[dier] dying" in err
    assert "node 'dier' died unexpectedly (exit status 3)" in err, err
    # The others were stopped with SIGINT, cleanly.
    assert f"[survivor] got {int(signal.SIGINT)}" in out, out
    assert "survivor stopped (exit status 0)" in err, err


def test_a_node_killed_by_a_signal_is_named(tmp_path):
    polite = write(tmp_path, "polite.py", POLITE)
    suicide = write(tmp_path, "suicide.py", SUICIDE)
    proc = start(launch_file(tmp_path, node("ok", polite), node("victim", suicide)))
    out, err = wait_output(proc)
    assert proc.returncode == 1
    assert "node 'victim' died unexpectedly (killed by signal 9 (SIGKILL))" in err, err


def test_a_node_that_ignores_signals_is_killed_after_the_timeout(tmp_path):
    stubborn = write(tmp_path, "stubborn.py", STUBBORN)
    proc = start(launch_file(tmp_path, node("mule", stubborn), timeout=1.0))
    time.sleep(2.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = wait_output(proc)
    assert proc.returncode == 1, out + err
    assert "mule did not stop within 1.0 s; sending SIGKILL" in err, err
    assert time.monotonic() - t0 < 5.0


def test_nodes_that_finish_end_the_launch(tmp_path):
    dies = write(tmp_path, "dies.py", DIES)
    proc = start(launch_file(tmp_path, node("oneshot", dies, 0.3, 0)))
    out, err = wait_output(proc)
    assert proc.returncode == 0, err
    assert "oneshot finished (exit status 0)" in err and "every node has finished" in err


def test_respawn(tmp_path):
    dies = write(tmp_path, "dies.py", DIES)
    proc = start(launch_file(tmp_path, node("phoenix", dies, 0.2, 1, respawn="true", respawn_delay=0.2)))
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    out, err = wait_output(proc)
    assert err.count("phoenix exited (exit status 1); respawning") >= 2, err
    assert out.count("[phoenix] up") >= 3, out


def test_bad_launch_files(tmp_path):
    cases = {
        "nodes: []\n": "no nodes",
        "nodes:\n  - {package: x, colour: red}\n": "unknown field `colour`",
        "nodes:\n  - {package: x, params_files: [nope.yaml]}\n": "nope.yaml does not exist",
        "nodes:\n  - {executable: /nonexistent/binary, name: ghost}\n": "starting ghost",
        "nodes: [1, 2\n": "test.launch.yaml",
    }
    for text, expected in cases.items():
        f = write(tmp_path, "test.launch.yaml", text)
        proc = start(f)
        out, err = wait_output(proc)
        assert proc.returncode != 0, text
        assert expected in err, f"{text!r}: {err}"
        assert "panicked" not in err
    proc = start(tmp_path / "missing.launch.yaml")
    _, err = wait_output(proc)
    assert proc.returncode == 2 and "missing.launch.yaml" in err


def test_sim_launch_file_dry_run():
    proc = start(REPO / "config" / "sim.launch.yaml", "--dry-run")
    out, err = wait_output(proc)
    assert proc.returncode == 0, err
    assert "sim: " in out and "__node:=sim" in out and "-p seed:=7" in out, out


def test_sim_launch_starts_and_stops_the_simulator():
    if not SIM_NODE.is_file():
        msg = f"{SIM_NODE} not built (cargo build -p sim_node)"
        if os.environ.get("SIM_REQUIRE_NODE") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    proc = start(REPO / "config" / "sim.launch.yaml")
    deadline = time.monotonic() + 90
    # The node logs to stderr; read it until the world is built.
    lines = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if "[sim]" in line and "world seed 7" in line:
            break
    assert any("world seed 7" in l for l in lines), "".join(lines)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = wait_output(proc, timeout=30)
    err = "".join(lines) + err
    assert proc.returncode == 0, err
    assert "sim stopped (exit status 0)" in err, err
