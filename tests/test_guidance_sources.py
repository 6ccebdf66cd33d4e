"""Pose sources of the guidance view: CSV playback, sliders, the LCM tracker bridge."""

import time

import numpy as np
import pytest

from lfdia_drake.demonstration import BodyTrajectory, Demonstration
from lfdia_drake.common.errors import InputError
from lfdia_drake.guidance.poses import DOWN, Playback, pose_from_sliders, sliders_from_pose, start_pose


def two_sample_demo():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = np.array([np.cos(0.5), 0.0, 0.0, np.sin(0.5)])  # 1 rad about z
    dev = BodyTrajectory(positions=np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]), quaternions=np.array([q0, q1]))
    return Demonstration(t=np.array([0.0, 2.0]), bodies={"device": dev, "workpiece": dev})


def test_playback_interpolates_linearly_and_on_the_shorter_arc():
    pb = Playback(two_sample_demo(), speed=2.0, loop=False)
    p, q = pb.pose(0.25)  # demo time 0.5 s: a quarter of the way
    np.testing.assert_allclose(p, [0.25, 0.5, 0.75])
    np.testing.assert_allclose(q, [np.cos(0.125), 0, 0, np.sin(0.125)], atol=1e-12)  # 0.25 rad
    np.testing.assert_allclose(pb.pose(10.0)[0], [1.0, 2.0, 3.0])  # held at the end
    assert set(pb.objects(0.0)) == {"workpiece"}
    looped = Playback(two_sample_demo(), loop=True)
    np.testing.assert_allclose(looped.pose(2.5)[0], [0.25, 0.5, 0.75])
    with pytest.raises(InputError, match="body 'tool'"):
        Playback(two_sample_demo(), body="tool")


def test_slider_pose_matches_drake_roll_pitch_yaw_and_round_trips():
    from pydrake.math import RollPitchYaw, RotationMatrix

    rng = np.random.default_rng(5)
    for _ in range(10):
        v = rng.uniform(-1, 1, 6)
        p, q = pose_from_sliders(*v)
        R = RotationMatrix(RollPitchYaw(v[3:])).matrix()
        from lfdia_drake.common.rotations import to_rotation_matrix

        np.testing.assert_allclose(to_rotation_matrix(q), R, atol=1e-12)
        back = sliders_from_pose(p, q)
        np.testing.assert_allclose([back[k] for k in ("x", "y", "z", "roll", "pitch", "yaw")], v, atol=1e-9)


def test_start_pose_points_down_over_the_middle_above_the_top_layer():
    centres = np.array([[0.0, 0.0, 0.1], [0.4, -0.2, 0.3]])
    p, q = start_pose(centres, 0.1)
    np.testing.assert_allclose(p, [0.2, -0.1, 0.35])
    np.testing.assert_allclose(q, DOWN)


def test_lcm_tracker_bridge_on_loopback():
    from pydrake.lcm import DrakeLcm

    from lfdia_drake.apps.gui.sources import LcmSource, encode_tracker_message

    url = "udpm://239.255.76.67:7493?ttl=0"  # ttl=0: never leaves this machine; port unique to this test
    src = LcmSource("LFDIA_TEST_TRACKER", url=url, fallback=(np.zeros(3), DOWN))
    np.testing.assert_allclose(src.pose(0.0)[0], np.zeros(3))  # nothing received yet: the fallback
    pub = DrakeLcm(url)
    q = np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0])
    pub.Publish("LFDIA_TEST_TRACKER", encode_tracker_message(
        {"device": ([0.1, -0.4, 0.25], q), "weld_box": ([0.0, -0.5, 0.05], [1.0, 0, 0, 0])}, timestamp_ms=42))
    deadline = time.monotonic() + 5
    while src.messages == 0:
        assert time.monotonic() < deadline, "no LCM message arrived on loopback"
        src.poll(50)
    p, q_got = src.pose(0.0)
    np.testing.assert_allclose(p, [0.1, -0.4, 0.25], atol=1e-7)  # lcmt_viewer_draw carries float32
    np.testing.assert_allclose(q_got, q, atol=1e-7)
    assert src.timestamp_ms == 42 and set(src.objects(0.0)) == {"weld_box"}


def test_tracker_message_decoding_rejects_bad_poses():
    from lfdia_drake.apps.gui.sources import decode_tracker_message, encode_tracker_message

    with pytest.raises(InputError, match="body 'device'"):
        decode_tracker_message(encode_tracker_message({"device": ([0, 0, 0], [0, 0, 0, 0])}))
    with pytest.raises(InputError, match="lcmt_viewer_draw"):
        decode_tracker_message(b"not a message")
