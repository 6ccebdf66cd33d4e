"""Tracked objects live (issue 18, item 2): LcmTrackedPoses takes poses from lcmt_viewer_draw messages, refuses
implausible jumps, stops on a stale tracker; in ``lfdia reproduce --track`` the coupling's field follows a
tracked obstacle (the distances logged by the Diagram are those to the moved shape, computed here)."""

import dataclasses
import json
import random
import threading
import time

import numpy as np
import pytest
import yaml
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from lfdia_drake.common.tracker_message import encode_tracker_message
from lfdia_drake.systems.tracked_poses import LcmTrackedPoses

Q0 = np.array([1.0, 0.0, 0.0, 0.0])


class _Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _system(**kw):
    lcm = DrakeLcm("memq://")
    clock = _Clock()
    tracker = LcmTrackedPoses(lcm, "T", objects={"workpiece": ([0.5, 0.0, 0.1], Q0)},
                              shapes=[("block", [0.4, 0.2, 0.1], Q0)], clock=clock, **kw)
    b = DiagramBuilder()
    b.AddSystem(tracker)
    sim = Simulator(b.Build())
    sim.Initialize()
    return lcm, clock, tracker, sim


def _step(sim, clock, dt=0.01):
    clock.t += dt
    sim.AdvanceTo(sim.get_context().get_time() + dt)


def _outputs(tracker, sim):
    ctx = tracker.GetMyContextFromRoot(sim.get_context())
    return tracker.GetOutputPort("workpiece_pose").Eval(ctx), tracker.GetOutputPort("shape_poses").Eval(ctx)


@pytest.mark.timeout(60)
def test_nominal_until_a_message_then_the_tracked_pose():
    lcm, clock, tracker, sim = _system()
    wp, shapes = _outputs(tracker, sim)
    assert wp[:3].tolist() == [0.5, 0.0, 0.1] and shapes[:3].tolist() == [0.4, 0.2, 0.1]
    q = np.array([np.cos(0.2), 0.0, 0.0, np.sin(0.2)])  # 0.4 rad about z
    lcm.Publish("T", encode_tracker_message({"block": ([0.41, 0.2, 0.1], q), "other": ([9, 9, 9], Q0)},
                                            timestamp_ms=1000))
    _step(sim, clock)
    wp, shapes = _outputs(tracker, sim)
    assert shapes[:3] == pytest.approx([0.41, 0.2, 0.1]) and shapes[3:] == pytest.approx(q)
    assert wp[:3].tolist() == [0.5, 0.0, 0.1]  # not in the message: still nominal
    assert tracker.summary()["used"]["block"]["p"] == pytest.approx([0.41, 0.2, 0.1])


@pytest.mark.timeout(60)
def test_an_implausible_jump_is_refused_and_held():
    lcm, clock, tracker, sim = _system(max_speed_m_s=1.0)
    lcm.Publish("T", encode_tracker_message({"block": ([0.4, 0.2, 0.1], Q0)}, timestamp_ms=1000))
    _step(sim, clock)
    # 0.5 m in 20 ms of tracker time: 25 m/s
    lcm.Publish("T", encode_tracker_message({"block": ([0.9, 0.2, 0.1], Q0)}, timestamp_ms=1020))
    _step(sim, clock)
    _, shapes = _outputs(tracker, sim)
    assert shapes[:3] == pytest.approx([0.4, 0.2, 0.1])
    [refusal] = tracker.summary()["refused"]
    assert refusal["name"] == "block" and "faster than --track-max-speed 1 m/s" in refusal["reason"]
    # 1 cm in 20 ms (0.5 m/s) from the last accepted pose: plausible, taken
    lcm.Publish("T", encode_tracker_message({"block": ([0.41, 0.2, 0.1], Q0)}, timestamp_ms=1040))
    _step(sim, clock)
    assert _outputs(tracker, sim)[1][:3] == pytest.approx([0.41, 0.2, 0.1])
    assert tracker.stop_reason() is None


@pytest.mark.timeout(60)
def test_a_stale_tracker_stops_with_its_reason():
    lcm, clock, tracker, sim = _system(stale_s=0.2)
    lcm.Publish("T", encode_tracker_message({"block": ([0.4, 0.2, 0.1], Q0)}, timestamp_ms=1000))
    for _ in range(15):  # 0.15 s without a message: not yet stale
        _step(sim, clock)
    assert tracker.stop_reason() is None
    for _ in range(10):
        _step(sim, clock)
    assert "tracker stale: nothing on LCM channel T for more than --track-stale-s 0.2 s" in tracker.stop_reason()


# -- the closed loop through the CLI -------------------------------------------------------------------------------

def _url():
    return f"udpm://239.255.76.67:{random.randint(20000, 60000)}?ttl=0"


class _Publisher:
    """Publishes ``poses`` at 50 Hz with increasing tracker timestamps for ``seconds`` (None: until stopped)."""

    def __init__(self, url, channel, poses, seconds=None):
        self.lcm, self.channel, self.poses, self.seconds = DrakeLcm(url), channel, poses, seconds
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        t0 = time.monotonic()
        while not self.stop.is_set() and (self.seconds is None or time.monotonic() - t0 < self.seconds):
            self.lcm.Publish(self.channel, encode_tracker_message(
                self.poses, timestamp_ms=int((time.monotonic() - t0) * 1000) + 1))
            time.sleep(0.02)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5)


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    from lfdia_drake.apps.example_job import BLOCK_GAINS
    from lfdia_drake.cli import main
    from lfdia_drake.data import example_path

    tmp = tmp_path_factory.mktemp("learned")
    task_file = tmp / "task.json"
    assert main(["learn", str(example_path("pick_and_place.csv")), "--out", str(task_file)]) == 0
    gains = tmp / "gains.yaml"
    gains.write_text(yaml.safe_dump(BLOCK_GAINS))
    return task_file, gains, sorted(BLOCK_GAINS)


def _first_skills(task_file, n, out):
    """The learned task cut to its first ``n`` skills, as a task file: a tracked run is paced to real time (and
    a stand-in beside it runs its 500 Hz plant all along), so a run of what a test needs costs a fraction of the
    whole task's 29 s."""
    task = json.loads(task_file.read_text())
    task["skills"] = task["skills"][:n]
    out.write_text(json.dumps(task))
    return out


@pytest.mark.timeout(600)
def test_reproduce_with_a_tracked_obstacle_field_follows_it(tmp_path, learned):
    """The block tracked 6 cm from its scenario pose: the Diagram's logged distances to it are the radial
    distances to the moved superquadric (computed here from the logged tool poses), not to the nominal one."""
    from lfdia_drake.apps.example_job import SCENARIO
    from lfdia_drake.apps.reproduce_job import run_reproduction, scenes_from_scenario
    from lfdia_drake.cli.reproduce_commands import _scenario
    from lfdia_drake.diagrams.closed_loop_plan import scene_field
    from lfdia_drake.fields.potential_fields import PotentialField
    from lfdia_drake.mtm.task import load_task
    from lfdia_drake.robot.collision import CollisionModel

    task_file, gains_file, names = learned
    # reach, grasp, move: move is the first skill coupled to the block (its scene has it)
    task, scenario = load_task(_first_skills(task_file, 3, tmp_path / "task.json")), _scenario(SCENARIO)
    gains = yaml.safe_load(gains_file.read_text())
    field, scenes, skill_scenes = scenes_from_scenario(task, scenario, CollisionModel(scenario).kinematics, gains)
    name = names[0]
    nominal = next(s.shape for s in field.shapes if s.name == name)
    moved_p = nominal.p_WS + np.array([0.0, 0.06, 0.0])
    url, channel = _url(), f"TRACK_{random.randint(0, 10**6)}"
    with _Publisher(url, channel, {name: (moved_p, nominal.q_WS)}):
        time.sleep(0.2)
        result = run_reproduction(task, scenario, tmp_path / "run", field=field, scenes=scenes,
                                  skill_scenes=skill_scenes, workpiece=False,
                                  track={"channel": channel, "url": url, "stale_s": 2.0, "max_speed_m_s": 1.0})
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    tracking = report["closed_loop"]["tracking"]
    assert tracking["used"][name]["p"] == pytest.approx(moved_p.tolist()) and tracking["refused"] == []
    assert tracking["messages"] > 10 and tracking["stop_reason"] is None
    # the tracker's poses are logged, and the verification checked the arm against the moved block
    assert result.run.tracked_poses[name][-1, :3] == pytest.approx(moved_p)
    assert report["verification"]["clearance_against"] == "tracked poses"
    run, plan = result.run, result.plan
    j = [s.name for s in plan.field.shapes].index(name)
    k = next(iter(skill_scenes))  # a coupled skill: its scene's end-effector and shapes
    assert task.skills[k].role == "move"
    moved = PotentialField(plan.field.end_effector, [dataclasses.replace(s, shape=s.shape.moved(moved_p))
                                                     if s.name == name else s for s in plan.field.shapes],
                           d_min=plan.field.d_min)
    f_moved, f_nominal = scene_field(moved, plan.scenes[skill_scenes[k]]), scene_field(plan.field,
                                                                                        plan.scenes[skill_scenes[k]])
    rows = np.flatnonzero(run.skill == k)[5::20]
    assert len(rows) > 3
    d_log = run.distances[rows, j]
    d_moved = np.array([f_moved.distances(run.pose[i, :3], run.pose[i, 3:])[f_moved.names.index(name)]
                        if name in f_moved.names else np.nan for i in rows])
    d_nominal = np.array([f_nominal.distances(run.pose[i, :3], run.pose[i, 3:])[f_nominal.names.index(name)]
                          if name in f_nominal.names else np.nan for i in rows])
    assert np.nanmax(np.abs(d_log - d_moved)) < 2e-3  # the logged distance lags one control period at most
    assert np.nanmax(np.abs(d_log - d_nominal)) > 0.01


@pytest.mark.timeout(600)
def test_reproduce_stops_when_the_tracker_goes_stale(tmp_path, capsys, learned):
    from lfdia_drake.apps.example_job import SCENARIO
    from lfdia_drake.cli import main

    task_file, gains_file, names = learned
    url, channel = _url(), f"TRACK_{random.randint(0, 10**6)}"
    with _Publisher(url, channel, {"unrelated": ([0, 0, 0], Q0)}, seconds=1.0):
        code = main(["reproduce", str(task_file), "--scenario", SCENARIO, "--out", str(tmp_path / "run"),
                     "--no-replay", "--track", f"lcm:{channel}", "--lcm-url", url, "--track-stale-s", "0.5"])
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    cl = report["closed_loop"]
    assert f"on LCM channel {channel}; used no pose; 0 refused; stopped: tracker stale" in capsys.readouterr().out
    assert code == 1 and cl["status"] == "halted"
    assert cl["stop_reason"].startswith(f"tracker stale: nothing on LCM channel {channel}")
    assert cl["simulated_s"] < 0.9 * sum(s["demonstrated_s"] for s in report["verification"]["skills"])


@pytest.mark.timeout(600)
def test_the_stand_in_is_the_tracker_of_a_reproduction(tmp_path, learned):
    """No third program: ``lfdia ur-sim --move block@0:... --publish-tracking lcm:CH`` moves the block 6 cm and
    publishes it; ``lfdia reproduce --track lcm:CH`` uses the block where the stand-in's plant has it."""
    from lfdia_drake.apps.example_job import SCENARIO
    from lfdia_drake.cli import main
    from tests.ur_sim_fixtures import sim_state, ur_sim

    task_file, gains_file, names = learned
    task_file = _first_skills(task_file, 1, tmp_path / "task.json")  # the reach: the tracker is used from the start
    url, channel = _url(), f"TRACK_{random.randint(0, 10**6)}"
    with ur_sim(SCENARIO, extra=["--move", "block@0:0.5,0.015,0.06", "--publish-tracking", f"lcm:{channel}",
                                 "--lcm-url", url]) as host:
        code = main(["reproduce", str(task_file), "--scenario", SCENARIO, "--out", str(tmp_path / "run"),
                     "--gains", str(gains_file), "--no-replay", "--track", f"lcm:{channel}", "--lcm-url", url,
                     "--track-stale-s", "2"])
        in_plant = sim_state(host)["obstacle_geometry"]["block"]["p"]
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    tracking = report["closed_loop"]["tracking"]
    assert code in (0, 1) and tracking["stop_reason"] is None and tracking["refused"] == []
    assert tracking["used"]["block"]["p"] == pytest.approx([0.5, 0.015, 0.06], abs=1e-6)  # float32 on the wire
    assert in_plant == pytest.approx([0.5, 0.015, 0.06], abs=1e-9)


def test_coupling_shape_poses_input_moves_the_field():
    """SuperquadricCoupling's ``shape_poses``: the outputs equal those of a PotentialField built with the moved
    shape; unconnected (or back at the nominal poses) they are the field's own."""
    from lfdia_drake.common import rotations as rot
    from lfdia_drake.fields.potential_fields import FieldShape, PotentialField
    from lfdia_drake.fields.radial_distance import EndEffectorShape
    from lfdia_drake.fields.superquadric import Superquadric
    from lfdia_drake.systems.superquadric_coupling import SuperquadricCoupling

    ee = EndEffectorShape.make([0.05, 0.05, 0.1], [1, 1])
    shape = Superquadric.make([0.1, 0.3, 0.1], [0.1, 0.1], [0.4, 0.0, -0.1], name="obstacle")
    gains = dict(lam=[2.0] * 3 + [60.0] * 3, iota=2.0, eta=2.0)
    field = PotentialField(ee, [FieldShape(shape, "obstacle", **gains)])
    p_moved, q_moved = np.array([0.35, 0.05, -0.12]), rot.from_axis_angle([0, 0, 1], 0.5)
    moved = PotentialField(ee, [FieldShape(shape.moved(p_moved, q_moved), "obstacle", **gains)])
    system = SuperquadricCoupling(field, period=None)
    ctx = system.CreateDefaultContext()
    p, q = np.array([0.3, 0.0, 0.08]), rot.from_axis_angle([0, 1, 0], 0.2)
    e_q = rot.orientation_error(np.array([1.0, 0, 0, 0]), q)
    z = np.array([1.0, 0.0, -0.3, 0.0, 0.4, 0.0])
    system.GetInputPort("tau").FixValue(ctx, [10.0])
    system.GetInputPort("pose").FixValue(ctx, rot.to_rigid_transform(p, q))
    system.GetInputPort("error_state").FixValue(ctx, np.concatenate([p - [1.0, 0, 0], e_q, z]))
    for ref, poses in ((field, None), (moved, np.concatenate([p_moved, q_moved])),
                       (field, np.concatenate([shape.p_WS, shape.q_WS]))):
        if poses is not None:
            system.GetInputPort("shape_poses").FixValue(ctx, poses)
        want = ref.evaluate(p, rot.to_rotation_matrix(q), e_q, z / 10.0, 10.0)
        np.testing.assert_allclose(system.GetOutputPort("distances").Eval(ctx), want.distances, rtol=1e-12)
        np.testing.assert_allclose(system.GetOutputPort("coupling_acceleration").Eval(ctx), want.c_acc, rtol=1e-10,
                                   atol=1e-14)
    assert abs(moved.distances(p, q)[0] - field.distances(p, q)[0]) > 2e-3  # the move mattered (4 mm here)


@pytest.mark.timeout(120)
def test_bad_tracking_flags_are_refused_with_their_names(tmp_path, capsys, learned):
    from lfdia_drake.cli import main

    task_file, _, _ = learned
    base = ["reproduce", str(task_file), "--scenario", "pick_place_example", "--out", str(tmp_path / "r")]
    assert main([*base, "--track", "udp:X"]) == 2
    assert "--track 'udp:X': expected lcm:CHANNEL" in capsys.readouterr().err
    assert main([*base, "--lcm-url", "memq://"]) == 2
    assert main([*base, "--track", "lcm:X", "--track-stale-s", "0"]) == 2
    assert "--track-stale-s 0.0 must be in (0, 10] s" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    sim = ["ur-sim", "--scenario", "pick_place_example", "--host", "127.0.0.1", "--duration", "0.1"]
    assert main([*sim, "--move", "block@x:1,2,3"]) == 2
    assert "--move 'block@x:1,2,3': T and x,y,z[,yaw_deg] must be numbers" in capsys.readouterr().err
    assert main([*sim, "--move", "nothing@1:0.5,0,0.1"]) == 2
    assert "--move: no obstacle named ['nothing'] in the scenario; have ['block']" in capsys.readouterr().err
    assert main([*sim, "--publish-tracking", "tcp:X"]) == 2


def test_a_backlog_of_messages_is_superseded_by_the_newest():
    """500 messages queued before the first update: the pose is the newest one's, the rest counted as
    superseded (not decoded: a backlog would stall the Diagram)."""
    from lfdia_drake.systems.tracked_poses import MAX_MESSAGES_PER_UPDATE

    lcm, clock, tracker, sim = _system()
    for k in range(500):
        lcm.Publish("T", encode_tracker_message({"block": ([0.4 + 1e-4 * k, 0.2, 0.1], Q0)}, timestamp_ms=1000 + 20 * k))
    sim.AdvanceTo(0.011)
    s = tracker.summary()
    assert s["messages"] == MAX_MESSAGES_PER_UPDATE and s["superseded"] == 500 - MAX_MESSAGES_PER_UPDATE
    assert s["used"]["block"]["p"] == pytest.approx([0.4 + 1e-4 * 499, 0.2, 0.1]) and s["refused"] == []
