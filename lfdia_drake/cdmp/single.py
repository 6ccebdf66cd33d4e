"""Learn one CDMP from a demonstration and reproduce it: the workflow behind
``lfdia learn``, ``lfdia rollout`` (for ``cdmp`` files) and ``lfdia example``.

Each step is a function the CLI, notebooks and tests share. Reports are
plain dicts with a ``schema`` field written by :func:`io_utils.write_json`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfdia_drake.common import rotations as rot
from lfdia_drake.cdmp.model import CartesianDmp, Rollout
from lfdia_drake.demonstration.container import BodyTrajectory, Demonstration
from lfdia_drake.demonstration.csv_format import read_demonstration, write_demonstration
from lfdia_drake.common.errors import InputError
from lfdia_drake.common.atomic_io import schema, write_json
from lfdia_drake.cdmp.settings import FitSettings  # noqa: F401  (re-exported)


def fit_body(demo: Demonstration, *, body: str = "device", settings: FitSettings = FitSettings()) -> CartesianDmp:
    """Fit a CDMP to one tracked body's pose trajectory."""
    traj = demo.body(body)
    return CartesianDmp.fit(
        demo.t, traj.positions, traj.quaternions, n_basis=settings.n_basis, stiffness=settings.stiffness,
        alpha_s=settings.alpha_s, weights_method=settings.weights_method,
        differentiation=settings.differentiation)


def learn_from_file(path, *, body: str = "device", settings: FitSettings = FitSettings()) -> CartesianDmp:
    """Read a demonstration CSV and fit a CDMP to ``body``."""
    return fit_body(read_demonstration(path, min_samples=4, required_bodies=(body,)), body=body, settings=settings)


def rollout_to_demonstration(r: Rollout, *, source: str = "cdmp rollout") -> Demonstration:
    """The reproduced trajectory as a Demonstration (body ``device``) for CSV output."""
    return Demonstration(t=r.t, bodies={"device": BodyTrajectory(r.positions, r.quaternions, name="device")},
                         source=source)


def imitation_errors(dmp: CartesianDmp, t, positions, quaternions, *, dt=None) -> dict:
    """RMS / max position (m) and orientation (rad) errors of the plain rollout
    against the demonstration, compared at the demonstration's own times."""
    t = np.asarray(t, float) - t[0]
    dt = float(np.median(np.diff(t))) if dt is None else dt
    r = dmp.rollout(dt=dt, duration=t[-1])
    p = _interp(r.t, r.positions, t)
    q = rot.normalize(_interp(r.t, r.quaternions, t))
    dp = np.linalg.norm(p - positions, axis=1)
    dq = rot.angle_between(q, quaternions)
    return {"rms_position_m": float(np.sqrt(np.mean(dp**2))), "max_position_m": float(dp.max()),
            "rms_orientation_rad": float(np.sqrt(np.mean(dq**2))), "max_orientation_rad": float(dq.max())}


def _interp(tr, values, t):
    return np.stack([np.interp(t, tr, values[:, j]) for j in range(values.shape[1])], axis=1)


def parse_vector(text: str, *, n: int, name: str) -> np.ndarray:
    """Parse ``"a,b,c"`` into n floats; InputError naming ``name`` otherwise."""
    try:
        vals = np.array([float(v) for v in str(text).split(",")], dtype=float)
    except ValueError:
        raise InputError(f"{name} must be {n} comma-separated numbers; got {text!r}") from None
    if vals.shape != (n,) or not np.all(np.isfinite(vals)):
        raise InputError(f"{name} must be {n} comma-separated finite numbers; got {text!r}")
    return vals


def rollout_report(dmp: CartesianDmp, r: Rollout, *, p_goal, q_goal, demo_errors=None) -> dict:
    """Report of one reproduction: timing, goal error, peak speeds."""
    speed = np.linalg.norm(r.velocities, axis=1)
    report = {
        "schema": schema("cdmp-rollout-report", 1),
        "method": r.method,
        "dt_s": float(r.t[1] - r.t[0]),
        "tau_demonstration_s": dmp.tau,
        "tau_reproduction_s": r.tau,
        "duration_s": float(r.t[-1]),
        "start": {"p_m": r.positions[0], "q_wxyz": r.quaternions[0]},
        "goal": {"p_m": np.asarray(p_goal), "q_wxyz": np.asarray(q_goal)},
        "final_position_error_m": float(np.linalg.norm(r.positions[-1] - p_goal)),
        "final_orientation_error_deg": float(np.degrees(rot.angle_between(r.quaternions[-1], q_goal))),
        "peak_speed_m_per_s": float(speed.max()),
        "peak_angular_speed_rad_per_s": float(np.linalg.norm(r.angular_velocities, axis=1).max()),
        "unit_quaternions_max_deviation": float(np.abs(np.linalg.norm(r.quaternions, axis=1) - 1).max()),
        "cdmp": {"n_basis": dmp.n_basis, "stiffness": dmp.stiffness, "alpha_s": dmp.alpha_s},
    }
    if demo_errors is not None:
        report["imitation"] = demo_errors
    return report


def write_rollout_outputs(out_dir, dmp: CartesianDmp, r: Rollout, report: dict, *, demo=None, body="device"):
    """Write ``trajectory.csv``, ``report.json`` and plots into ``out_dir``."""
    from lfdia_drake.common.plotting import plot_pose_trajectories

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_demonstration(out / "trajectory.csv", rollout_to_demonstration(r))
    series = []
    if demo is not None:
        traj = demo.body(body)
        series.append(("demonstration", demo.t - demo.t[0], traj.positions, traj.quaternions))
    series.append(("reproduction", r.t, r.positions, r.quaternions))
    plots = plot_pose_trajectories(series, out, stem="pose")
    report = dict(report, files=["trajectory.csv", "report.json", *[p.name for p in plots]])
    write_json(out / "report.json", report)
    return report
