"""RTDE wire format and the simulated controller's script protocol, without sockets or Drake."""

import struct

import numpy as np
import pytest

from lfdia_drake.hardware.rtde_wire import (OUTPUT_TYPES, Message, MessageReader, Recipe, pack_message,
                                            parse_setup_outputs, variable_type)
from lfdia_drake.hardware.safety import JointLimits
from lfdia_drake.hardware.ur_controller import DONE, READY, UrControllerModel
from lfdia_drake.hardware.ur_dashboard import DashboardState, dashboard_reply
from lfdia_drake.hardware.ur_outputs import output_values, pose_vector, ur5e_flange_pose
from lfdia_drake.robot.kinematics import dh_forward_kinematics


def test_messages_reassemble_from_any_split():
    stream = pack_message(Message.START) + pack_message(Message.DATA_PACKAGE, b"\x01abc") * 3
    rng = np.random.default_rng(3)
    for _ in range(20):
        cuts = np.sort(rng.choice(np.arange(1, len(stream)), 4, replace=False))
        reader, got = MessageReader(), []
        for part in np.split(np.frombuffer(stream, np.uint8), cuts):
            got += reader.feed(part.tobytes())
        assert got == [(Message.START, b"")] + [(Message.DATA_PACKAGE, b"\x01abc")] * 3


def test_recipe_layout_is_big_endian_in_recipe_order():
    r = Recipe(2, ("input_int_register_0", "input_double_register_0", "tool_digital_output_mask"),
               ("INT32", "DOUBLE", "UINT8"))
    payload = r.pack({"input_int_register_0": 11, "input_double_register_0": 0.5, "tool_digital_output_mask": 1})
    assert payload == struct.pack(">Bid B".replace(" ", ""), 2, 11, 0.5, 1)
    assert r.unpack(payload)["input_double_register_0"] == 0.5


def test_setup_outputs_parses_frequency_and_trailing_comma():
    f, names = parse_setup_outputs(struct.pack(">d", 125.0) + b"timestamp,actual_q,")
    assert f == 125.0 and names == ["timestamp", "actual_q"]
    assert variable_type("actual_q", direction="output") == "VECTOR6D"
    assert variable_type("input_int_register_23", direction="input") == "INT32"
    assert variable_type("input_int_register_48", direction="input") is None
    assert variable_type("actual_q", direction="input") is None


def _command(c, cmd, doubles=(), **ints):
    c.write_inputs({"input_int_register_0": cmd, "input_int_register_1": ints.get("async_", 0),
                    **{f"input_double_register_{i}": v for i, v in enumerate(doubles)}})


def test_movej_handshake_ready_done_clear_like_the_control_script():
    q0 = np.zeros(6)
    c = UrControllerModel(q0)
    assert c.upload_program("def rtde_control():\n  global reg_offset_int = 0\nend")
    c.step()
    assert c.out_int[0] == READY and c.runtime_state == 2
    q1 = np.array([0.2, -0.1, 0.3, 0.0, 0.1, 0.0])
    _command(c, 1, [*q1, 1.0, 2.0])
    c.step()
    assert c.out_int[0] == READY and c.busy == 1  # blocking movej: the script is busy, not yet done
    for _ in range(2000):
        c.step()
        if c.out_int[0] == DONE:
            break
    assert c.out_int[0] == DONE and np.allclose(c.q_ref, q1)
    _command(c, 0)
    c.step()
    assert c.out_int[0] == READY


def test_watchdog_stops_the_program_when_the_command_register_is_not_refreshed():
    c = UrControllerModel(np.zeros(6))
    c.upload_program("def rtde_control():\nend")
    _command(c, 35, [10.0])  # setWatchdog(10 Hz)
    c.step()
    _command(c, 0)
    for _ in range(40):  # 80 ms < 100 ms: still running
        c.step()
    assert c.program_running
    for _ in range(20):
        c.step()
    assert not c.program_running and "watchdog" in c.events[-1][1]


def test_servoj_target_beyond_limits_is_a_protective_stop_and_is_logged():
    c = UrControllerModel(np.zeros(6))
    c.upload_program("def rtde_control():\nend")
    _command(c, 11, [0, 0, 4.0, 0, 0, 0, 0.5, 0.5, 0.002, 0.1, 300])
    c.step()
    assert c.protective_stopped and not c.program_running
    assert c.received_targets[-1][2][2] == 4.0


def test_controller_reference_respects_speed_limits_in_servoj():
    c = UrControllerModel(np.zeros(6), limits=JointLimits())
    c.upload_program("def rtde_control():\nend")
    _command(c, 11, [3.0, 0, 0, 0, 0, 0, 0.5, 0.5, 0.002, 0.03, 2000])
    q = []
    for _ in range(300):
        q.append(c.step().copy())
    v = np.diff(np.array(q), axis=0) / c.dt
    assert np.abs(v).max() <= np.pi + 1e-9


def test_io_masks_set_only_the_masked_bits():
    c = UrControllerModel(np.zeros(6))
    c.write_inputs({"tool_digital_output_mask": 1, "tool_digital_output": 1})
    c.write_inputs({"standard_digital_output_mask": 0b100, "standard_digital_output": 0b111})
    assert c.digital_out == (1 << 16) | 0b100
    c.write_inputs({"tool_digital_output_mask": 1, "tool_digital_output": 0})
    assert c.digital_out == 0b100


def test_dashboard_replies_that_ur_rtde_parses():
    c, s = UrControllerModel(np.zeros(6)), DashboardState()
    assert dashboard_reply("PolyscopeVersion", c, s).startswith("URSoftware 5.15.0.0")
    assert dashboard_reply("get serial number", c, s).isdigit()
    assert dashboard_reply("is in remote control", c, s) == "true"
    c.trigger_protective_stop("test")
    assert dashboard_reply("safetystatus", c, s) == "Safetystatus: PROTECTIVE_STOP"
    assert dashboard_reply("unlock protective stop", c, s) == "Protective stop releasing"
    assert not c.protective_stopped
    assert dashboard_reply("stop", c, s) == "Stopped"
    assert dashboard_reply("fly", c, s).startswith("could not understand")


def test_outputs_cover_every_variable_and_the_tcp_pose_matches_dh_fk():
    from scipy.spatial.transform import Rotation

    q = np.array([0.1, -1.2, 1.3, -0.4, 0.5, 0.6])
    p, R = ur5e_flange_pose(q)
    X = dh_forward_kinematics(q)
    assert np.allclose(p, X[:3, 3]) and np.allclose(R, X[:3, :3])
    pose = pose_vector(p, R)
    assert np.allclose(Rotation.from_rotvec(pose[3:]).as_matrix(), R)
    c = UrControllerModel(q)
    values = output_values(c, DashboardState(), timestamp=0.0, q=q, qd=np.zeros(6), qdd=np.zeros(6),
                           tcp_pose=pose, tcp_speed=np.zeros(6), target_tcp_pose=pose)
    assert values["safety_status_bits"] == 1 and values["robot_mode"] == 7 and values["runtime_state"] == 1
    assert set(OUTPUT_TYPES) <= set(values)  # every variable of the RTDE guide has a value


@pytest.mark.parametrize("angle", [1e-12, 1.0, np.pi - 1e-9])
def test_pose_vector_near_the_singular_angles(angle):
    from scipy.spatial.transform import Rotation

    rv = angle * np.array([0.6, 0.0, 0.8])
    R = Rotation.from_rotvec(rv).as_matrix()
    assert np.allclose(Rotation.from_rotvec(pose_vector(np.zeros(3), R)[3:]).as_matrix(), R, atol=1e-7)
