"""A station driven by a joint trajectory: the arm without the skill Diagram (tests, benchmarks, by hand)."""

from __future__ import annotations

import numpy as np


def station_on_joint_trajectory(builder, station, t, knots, gripper_opening: float):
    """Add ``station`` to ``builder`` with ``ur5e.position`` fed by the first-order hold through ``knots``.

    Parameters
    ----------
    builder : pydrake DiagramBuilder
    station : a station of :func:`~lfdia_drake.diagrams.station.MakeStation` (simulated or RTDE)
    t : (K,) s, increasing
    knots : (6, K) rad, the joint positions at ``t``
    gripper_opening : m, held on ``gripper.command``

    Returns the station as added.
    """
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    st = builder.AddSystem(station)
    trajectory = PiecewisePolynomial.FirstOrderHold(np.asarray(t, float), np.asarray(knots, float))
    src = builder.AddSystem(TrajectorySource(trajectory))
    builder.Connect(src.get_output_port(), st.GetInputPort("ur5e.position"))
    gripper = builder.AddSystem(ConstantVectorSource([gripper_opening]))
    builder.Connect(gripper.get_output_port(), st.GetInputPort("gripper.command"))
    return st
