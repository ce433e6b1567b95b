"""What an independent Cyclone DDS peer (default settings: Cyclone's own 1 MB receive-buffer
request, loopback) receives from camera_driver at the 640x480x30 profile: rate, lost frames
(from stamp gaps) and sizes, on /compressed and /compressedDepth alone (the image_transport
user's case) and with the raw topics subscribed too. Prints figures; asserts nothing.

    cargo build -p camera_driver && .venv/bin/python tests/camera_driver/measure_rate.py [seconds]
"""

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import test_camera_driver as t  # noqa: E402  (folder writer, node start, types)

R, S, T = t.R, t.S, t.T


def measure(peer, topics, seconds):
    subs = {name: peer.subscribe(name, ty, t.QOS_SENSOR) for name, ty in topics.items()}
    for s in subs.values():
        s.wait(1, 30.0)
        s.take()
    got = {name: [] for name in subs}
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        for name, s in subs.items():
            got[name] += s.take()
        time.sleep(0.001)
    for name, msgs in got.items():
        stamps = np.array(sorted(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs))
        span = stamps[-1] - stamps[0] if len(stamps) > 1 else 0.0
        expected = round(span * t.FPS) + 1 if len(stamps) else 0
        size = np.mean([len(m.data) for m in msgs]) / 1024 if msgs else 0
        print(f"  {name:<62} {len(msgs) / seconds:5.1f} Hz  {len(msgs):5d} received, "
              f"{max(0, expected - len(msgs)):4d} lost, {size:7.1f} KiB each")


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    with tempfile.TemporaryDirectory() as tmp:
        folder = t.make_folder(Path(tmp) / "frames", n=30, bad={})
        dom = R.random_domain_id(201, 230)
        node = t.start(folder, dom, Path(tmp) / "node.log")
        try:
            with R.Peer(domain_id=dom, node_name="rate_peer") as p:
                cam = t.CAM
                print(f"camera_driver {t.W}x{t.H}x{t.FPS}, {seconds:.0f} s per case, Cyclone DDS peer:")
                print("compressed only:")
                measure(p, {f"{cam}/color/image_raw/compressed": S.CompressedImage,
                            f"{cam}/aligned_depth_to_color/image_raw/compressedDepth": S.CompressedImage},
                        seconds)
                print("compressed + raw:")
                measure(p, {f"{cam}/color/image_raw/compressed": S.CompressedImage,
                            f"{cam}/aligned_depth_to_color/image_raw/compressedDepth": S.CompressedImage,
                            f"{cam}/color/image_raw": T.Image,
                            f"{cam}/aligned_depth_to_color/image_raw": T.Image}, seconds)
        finally:
            node.stop()
            print("node:", [l for l in node.text().splitlines() if "published" in l][-1:])


if __name__ == "__main__":
    main()
