"""A node stops cleanly on SIGINT and SIGTERM (exit status 0, its shutdown line logged)."""
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
FIXTURE = os.environ.get("INTEROP_FIXTURE", str(REPO / "target/debug/interop_fixture"))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_clean_shutdown(sig):
    if not Path(FIXTURE.split()[0]).exists():
        if os.environ.get("INTEROP_REQUIRE_FIXTURE") == "1":
            pytest.fail(f"{FIXTURE} not built")
        pytest.skip(f"{FIXTURE} not built")
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(221, 232)))
    proc = subprocess.Popen([FIXTURE, "--ros-args", "-r", "__node:=shutdown_probe"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(2.0)
        assert proc.poll() is None, "the node died before the signal"
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, f"exit status {proc.returncode}; output:\n{out[-2000:]}"
    assert "shutting down" in out, out[-2000:]
    assert "ERROR" not in out, f"errors while shutting down:\n{out[-2000:]}"
