"""Figures of the learning phase (thesis Figs. 6.4 to 6.6) for a learned task.

* ``demonstration.png``: each body's time series with the crop lines (Fig. 6.4);
* ``distances.png``: the segmentation distances with the transitions (red)
  and gripper instants (purple) (Fig. 6.5; auto segmentation only);
* ``learned.png``: the learned motion without spatial or temporal scaling
  against the demonstration (Fig. 6.6).
"""

from __future__ import annotations

from pathlib import Path

from lfdia_drake.demonstration.processing import Crop, plot_verification, resample_uniform
from lfdia_drake.common.plotting import pyplot, save_figure
from lfdia_drake.mtm.segmentation import SegmentationSettings, distances


def _skill_lines(ax, task, offset=0.0):
    for s in task.skills:
        ax.axvline(s.t_start_s - offset, color="r", lw=0.8)
    ax.axvline(task.skills[-1].t_end_s - offset, color="r", lw=0.8)
    for s in task.skills:
        for g in s.gripper:
            ax.axvline(g.t_s - offset, color="purple", lw=0.8, ls=":")


def plot_distances(demo, task, path):
    """Fig. 6.5: distances of Table 4.3 with transitions and gripper instants."""
    plt = pyplot()
    d = distances(demo, SegmentationSettings())
    labels = {"device_workpiece": "device - workpiece", "workpiece_initial": "workpiece - initial position",
              "workpiece_assembly": "workpiece - assembly point", "device_assembly": "device - assembly point"}
    fig, axes = plt.subplots(len(labels), 1, figsize=(11, 8), sharex=True)
    for ax, (key, label) in zip(axes, labels.items()):
        ax.plot(d["t"], d[key])
        ax.set_ylabel(f"{label}\n(m)", fontsize=8)
        _skill_lines(ax, task)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("segmentation distances: skill transitions (red), gripper (purple)")
    return save_figure(fig, path)


def plot_learned(demo, task, path):
    """Fig. 6.6: learned motion (industrial mode, no relocation) vs demonstration."""
    from lfdia_drake.mtm.reproduction import reproduce

    plt = pyplot()
    run = reproduce(task, mode="industrial", dt=1.0 / demo.sample_rate)
    t0 = task.skills[0].t_start_s
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(demo.t - t0, demo.device.positions[:, j], color="0.6", label="demonstration")
        ax.plot(run.t, run.positions[:, j], label="learned (skills)")
        ax.set_ylabel(f"{'xyz'[j]} (m)")
        for s in run.skills:
            ax.axvline(s.t_start_s, color="r", lw=0.6)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s) from the first skill's start")
    fig.suptitle(f"learned motion, accuracy '{task.accuracy}', no scaling")
    return save_figure(fig, path)


def plot_learning(demo, task, out_dir) -> list:
    """Write the learning figures into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    demo = resample_uniform(demo)
    crop = Crop(*task.segmentation["crop_s"])
    paths = [plot_verification(demo, crop, out / "demonstration.png")]
    if task.segmentation.get("method") == "auto" and "workpiece" in demo.bodies and "assembly_point" in demo.bodies:
        paths.append(plot_distances(demo, task, out / "distances.png"))
    paths.append(plot_learned(demo, task, out / "learned.png"))
    return paths


__all__ = ["plot_distances", "plot_learned", "plot_learning"]
