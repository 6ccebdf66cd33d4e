"""Guidance refresh rate with 1,000 and 10,000 active voxels (issue 12).

For each size: a synthetic map (2 cm voxels) whose voxels are all
non-reproducible for the device pointing down (so every voxel is active)
and reproducible for a 45 deg tilt; the device circles just above the top
layer, so the near set changes on every frame.

Measured, side by side:
- server-side cost per frame of :meth:`GuidanceView.update` (activation
  rule + Meshcat messages, batched: at most two point clouds per frame),
  with the near set changing every frame, and with the whole active set
  changing every frame (the device alternating down / tilted: the worst
  case, both clouds re-sent);
- the baseline the issue warns against, one Meshcat object per voxel
  (SetObject + SetTransform per active voxel), 1,000 voxels only;
- with headless chromium connected, the server updating at 30 and 60 Hz:
  new device poses per second the page showed (counted in the page on
  animation frames), websocket messages per second it received, and the
  frames it rendered (software GL, swiftshader); and the same at 30 Hz with
  the fade measured from the device's grid cell (the view's default).

Run: .venv/bin/python benchmarks/bench_guidance.py [--seconds 5]
"""

from __future__ import annotations

import argparse
import os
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
window.__poses = 0;  // animation frames showing a new device pose: the guidance frames the user sees
window.__last = null;
(function tick() {
  window.__raf++;
  try {
    const o = viewer.scene_tree.find(['guidance', 'device']).object.position;
    const key = o.x + ',' + o.y + ',' + o.z;
    if (key !== window.__last) { window.__poses++; window.__last = key; }
  } catch (e) {}
  requestAnimationFrame(tick);
})();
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


def time_batched(meshcat, vm, frames: int, *, snap_fade: bool = False, flip: bool = False):
    from lfdia_drake.apps.gui.view import GuidanceView
    from lfdia_drake.common.rotations import from_rpy
    from lfdia_drake.guidance.voxels import VoxelRule

    view = GuidanceView(meshcat, vm, VoxelRule(fade_distance_m=0.1), snap_fade=snap_fade)
    view.update(*device_path(vm, 0))
    dt, sent, active = [], 0, 0
    for k in range(1, frames + 1):
        p, q = device_path(vm, k)
        if flip and k % 2:  # tilted 45 deg on odd frames: the whole active set changes every frame
            q = from_rpy(np.pi, np.pi / 4, 0.0)
        s = view.update(p, q)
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
        page.evaluate("(window.__msgs = [], window.__raf = 0, window.__poses = 0, 0)")
        t0, k = time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds:
            k += 1
            view.update(*device_path(vm, 1000 + k, speed_m_s=speed_m_s, rate_hz=rate_hz))
            time.sleep(max(0.0, t0 + k / rate_hz - time.perf_counter()))
        server_s = time.perf_counter() - t0
        time.sleep(1.0)  # let the last messages arrive
        msgs = page.evaluate("window.__msgs")
        raf = page.evaluate("window.__raf")
        poses = page.evaluate("window.__poses")
    m = np.array(msgs, float).reshape(-1, 2)
    clouds = m[m[:, 1] >= min_cloud_bytes]
    span = (clouds[-1, 0] - clouds[0, 0]) / 1e3 if len(clouds) > 1 else float("nan")
    all_span = (m[-1, 0] - m[0, 0]) / 1e3 if len(m) > 1 else float("nan")
    small = m[m[:, 1] < 1000]  # the per-frame device SetTransform (and rare SetProperty) messages
    return {"server_fps": k / server_s, "browser_cloud_msgs_per_s": (len(clouds) - 1) / span / 2.0,
            "browser_msgs_per_s": len(m) / all_span, "cloud_msgs": len(clouds), "pose_fps": poses / (server_s + 1.0),
            "frames_received_per_s": len(small) / all_span,
            "browser_mb_per_s": m[:, 1].sum() / 1e6 / max(span, 1e-9), "rendered_fps": raf / (server_s + 1.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--rates", default="30,60", help="server update rates to try with the browser, Hz")
    args = ap.parse_args(argv)
    from pydrake.geometry import Meshcat, MeshcatParams

    load = open("/proc/loadavg").read().split()[0] if platform.system() == "Linux" else "?"
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {load}, "
          f"Python {platform.python_version()}")
    for n in (1000, 10000):
        meshcat = Meshcat(MeshcatParams(host="127.0.0.1", port=None))
        vm = synthetic_map(n)
        dt, per_frame, active, view = time_batched(meshcat, vm, args.frames)
        line = (f"{n:6d} voxels (active {active}): batched update {1e3 * dt.mean():.2f} ms mean, "
                f"{1e3 * np.percentile(dt, 95):.2f} ms p95 ({1 / dt.mean():.0f} Hz), {per_frame:.1f} clouds/frame")
        dt_flip, per_flip, _, _ = time_batched(meshcat, vm, args.frames, flip=True)
        line += (f"; active set changing every frame {1e3 * dt_flip.mean():.2f} ms "
                 f"({per_flip:.1f} clouds/frame)")
        if n == 1000:
            base = time_per_voxel(meshcat, vm, 10)
            line += f"; per-voxel baseline {1e3 * base.mean():.1f} ms ({base.mean() / dt.mean():.0f}x slower)"
        print(line, flush=True)
        if not args.no_browser:
            # a cloud message carries at least 12 bytes per point of the smaller cloud
            for rate in (float(x) for x in args.rates.split(",")):
                r = browser_rate(meshcat, view, vm, args.seconds, min_cloud_bytes=min(4000, 6 * n), rate_hz=rate)
                print(f"         browser at {rate:.0f} Hz: server sent {r['server_fps']:.1f} frames/s, page received "
                      f"{r['frames_received_per_s']:.1f} frames/s ({r['browser_msgs_per_s']:.0f} messages/s, "
                      f"{r['browser_mb_per_s']:.2f} MB/s), showed {r['pose_fps']:.1f} new device poses/s, "
                      f"rendered {r['rendered_fps']:.1f} fps", flush=True)
            # a device moving at 0.25 m/s, fade from its grid cell: clouds re-sent on cell crossings only
            view2 = time_batched(meshcat, vm, 2, snap_fade=True)[3]
            r = browser_rate(meshcat, view2, vm, args.seconds, min_cloud_bytes=min(4000, 6 * n), rate_hz=30.0,
                             speed_m_s=0.25)
            print(f"         browser at 30 Hz, device at 0.25 m/s, snapped fade: page received "
                  f"{r['frames_received_per_s']:.1f} frames/s ({r['browser_msgs_per_s']:.0f} messages/s), showed "
                  f"{r['pose_fps']:.1f} new device poses/s, rendered {r['rendered_fps']:.1f} fps", flush=True)
        del view, meshcat


if __name__ == "__main__":
    main()
