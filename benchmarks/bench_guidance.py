"""Guidance refresh rate with 1,000 and 10,000 active voxels (issue 12).

For each size: a synthetic map whose voxels are all non-reproducible for
the device's orientation (so every voxel is active), the device circling
just above the top layer so that the near/faded split, and hence both
point clouds, change on every frame (the worst case).

Measured, side by side:
- server-side cost per frame of :meth:`GuidanceView.update` (activation
  rule + Meshcat messages), batched (two point clouds per frame);
- the baseline the issue warns against, one Meshcat object per voxel
  (SetObject + SetTransform per active voxel), 1,000 voxels only;
- with headless chromium connected: frames per second the page received
  (websocket messages counted in the page) while the server updates as fast
  as it can for a few seconds, and the frames the page rendered.

Run: .venv/bin/python benchmarks/bench_guidance.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

COUNTER = """
window.__msgs = [];
const _WS = window.WebSocket;
window.WebSocket = function(...args) {
  const ws = new _WS(...args);
  ws.addEventListener('message', e => {
    const n = e.data.size !== undefined ? e.data.size : (e.data.byteLength || e.data.length || 0);
    window.__msgs.push([performance.now(), n]);
  });
  return ws;
};
window.WebSocket.prototype = _WS.prototype;
window.__raf = 0;
(function tick() { window.__raf++; requestAnimationFrame(tick); })();
"""


def synthetic_map(n_voxels: int, step: float = 0.02):
    from lfdia_drake.guidance.voxels import VoxelMap

    side = int(np.ceil(n_voxels ** (1 / 3)))
    g = np.stack(np.meshgrid(*(np.arange(side) * step,) * 3, indexing="ij"), -1).reshape(-1, 3)[:n_voxels]
    g[:, :2] -= 0.5 * step * (side - 1)
    down = np.tile([0.0, 0.0, -1.0], (len(g), 1))
    tilt = np.tile([np.sqrt(0.5), 0.0, -np.sqrt(0.5)], (len(g), 1))
    positions = np.vstack([g, g])
    axes = np.vstack([down, tilt])
    status = np.concatenate([np.full(len(g), 2), np.zeros(len(g), int)])
    return VoxelMap.from_poses(positions, axes, status, size=step)


def device_path(vm, k: int, *, speed_m_s: float | None = None, rate_hz: float = 30.0):
    """Circle over the top layer; by default 0.05 rad per frame, else ``speed_m_s`` at ``rate_hz``."""
    top = vm.centres[:, 2].max() + 0.5 * vm.size
    r = 0.3 * np.ptp(vm.centres[:, 0])
    a = 0.05 * k if speed_m_s is None else speed_m_s * k / rate_hz / r
    return np.array([r * np.cos(a), r * np.sin(a), top]), np.array([0.0, 1.0, 0.0, 0.0])


def time_batched(meshcat, vm, frames: int, *, snap_fade: bool = False):
    from lfdia_drake.apps.gui.view import GuidanceView
    from lfdia_drake.guidance.voxels import VoxelRule

    view = GuidanceView(meshcat, vm, VoxelRule(fade_distance_m=0.1), snap_fade=snap_fade)
    view.update(*device_path(vm, 0))
    dt, sent, active = [], 0, 0
    for k in range(1, frames + 1):
        s = view.update(*device_path(vm, k))
        dt.append(s.seconds)
        sent += s.clouds_sent
        active = s.active
    return np.array(dt), sent / frames, active, view


def time_per_voxel(meshcat, vm, frames: int):
    """Baseline: one Meshcat box per active voxel, recreated per frame."""
    from pydrake.geometry import Box, Rgba
    from pydrake.math import RigidTransform

    from lfdia_drake.guidance.voxels import VoxelRule, activate, forward_axis

    rule = VoxelRule(fade_distance_m=0.1)
    dt = []
    box = Box(vm.size, vm.size, vm.size)
    for k in range(frames):
        t0 = time.perf_counter()
        p, q = device_path(vm, k)
        a = activate(vm, p, forward_axis(q), rule)
        meshcat.Delete("/baseline")
        for i in a.near:
            meshcat.SetObject(f"/baseline/{i}", box, Rgba(0.9, 0, 0, 0.55))
            meshcat.SetTransform(f"/baseline/{i}", RigidTransform(vm.centres[i]))
        for i in a.faded:
            meshcat.SetObject(f"/baseline/{i}", box, Rgba(0.9, 0, 0, 0.15))
            meshcat.SetTransform(f"/baseline/{i}", RigidTransform(vm.centres[i]))
        dt.append(time.perf_counter() - t0)
    meshcat.Delete("/baseline")
    return np.array(dt)


def browser_rate(meshcat, view, vm, seconds: float, min_cloud_bytes: int, rate_hz: float, speed_m_s=None):
    from lfdia_drake.apps.gui.headless import HeadlessPage

    with HeadlessPage(meshcat.web_url(), init_script=COUNTER) as page:
        page.wait_for("window.__msgs && window.__msgs.length > 0")
        time.sleep(1.0)
        page.evaluate("(window.__msgs = [], window.__raf = 0, 0)")
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds:
            k += 1
            view.update(*device_path(vm, 1000 + k, speed_m_s=speed_m_s, rate_hz=rate_hz))
            time.sleep(max(0.0, t0 + k / rate_hz - time.perf_counter()))
        server_s = time.perf_counter() - t0
        time.sleep(1.0)  # let the last messages arrive
        msgs = page.evaluate("window.__msgs")
        raf = page.evaluate("window.__raf")
    m = np.array(msgs, float).reshape(-1, 2)
    clouds = m[m[:, 1] >= min_cloud_bytes]
    span = (clouds[-1, 0] - clouds[0, 0]) / 1e3 if len(clouds) > 1 else float("nan")
    all_span = (m[-1, 0] - m[0, 0]) / 1e3 if len(m) > 1 else float("nan")
    return {"server_fps": k / server_s, "browser_cloud_msgs_per_s": (len(clouds) - 1) / span / 2.0,
            "browser_msgs_per_s": len(m) / all_span, "cloud_msgs": len(clouds),
            "browser_mb_per_s": m[:, 1].sum() / 1e6 / max(span, 1e-9), "rendered_fps": raf / (server_s + 1.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--rates", default="30,60", help="server update rates to try with the browser, Hz")
    args = ap.parse_args(argv)
    from pydrake.geometry import Meshcat, MeshcatParams

    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}")
    for n in (1000, 10000):
        meshcat = Meshcat(MeshcatParams(host="127.0.0.1", port=None))
        vm = synthetic_map(n)
        dt, per_frame, active, view = time_batched(meshcat, vm, args.frames)
        line = (f"{n:6d} voxels (active {active}): batched update {1e3 * dt.mean():.2f} ms mean, "
                f"{1e3 * np.percentile(dt, 95):.2f} ms p95 ({1 / dt.mean():.0f} Hz), {per_frame:.1f} clouds/frame")
        if n == 1000:
            base = time_per_voxel(meshcat, vm, 10)
            line += f"; per-voxel baseline {1e3 * base.mean():.1f} ms ({base.mean() / dt.mean():.0f}x slower)"
        print(line, flush=True)
        if not args.no_browser:
            # a cloud message carries at least 12 bytes per point of the smaller cloud
            for rate in (float(x) for x in args.rates.split(",")):
                r = browser_rate(meshcat, view, vm, args.seconds, min_cloud_bytes=min(4000, 6 * n), rate_hz=rate)
                print(f"         browser at {rate:.0f} Hz: server sent {r['server_fps']:.1f} frames/s, page received "
                      f"{r['browser_cloud_msgs_per_s']:.1f} frames/s (2 clouds each), "
                      f"{r['browser_mb_per_s']:.2f} MB/s, rendered {r['rendered_fps']:.1f} fps", flush=True)
            # a device moving at 0.25 m/s, fade from its grid cell: clouds re-sent on cell crossings only
            view2 = time_batched(meshcat, vm, 2, snap_fade=True)[3]
            r = browser_rate(meshcat, view2, vm, args.seconds, min_cloud_bytes=min(4000, 6 * n), rate_hz=30.0,
                             speed_m_s=0.25)
            print(f"         browser at 30 Hz, device at 0.25 m/s, snapped fade: page received "
                  f"{r['browser_msgs_per_s']:.1f} messages/s, {r['cloud_msgs'] / args.seconds:.1f} cloud messages/s, "
                  f"rendered {r['rendered_fps']:.1f} fps", flush=True)
        del view, meshcat


if __name__ == "__main__":
    main()
