"""The sender process publishes its last read into the shared block field by field, under the seqlock."""

import types
from multiprocessing import shared_memory

import numpy as np

from lfdia_drake.hardware import servo_process as sp
from lfdia_drake.hardware.servo_sender import SenderStats


def test_publish_writes_every_field_where_the_parent_reads_it_and_leaves_the_seqlock_even():
    shm = shared_memory.SharedMemory(create=True, size=8 * sp._FLOATS + sp._DETAIL_BYTES)
    try:
        shared = sp._Shared(shm)
        shared.f[:] = -7.0
        shared.f[sp._OFF["seq"].start] = 4.0
        q, qd, tcp, force = [0.1 * i for i in range(6)], [1.0 + i for i in range(6)], [2.0] * 6, [3.0] * 6
        status = (7, 1, 2)
        sender = types.SimpleNamespace(
            sh=shared, stats=SenderStats(ticks=11, sent=10, clamped=3, missed=2, starved=1, paused_s=0.25,
                                         max_tracking_error_rad=0.01, max_gap_s=0.004),
            _snapshot=(q, qd, tcp, force, status, np.full(6, 0.5), np.full(6, -0.5), (0.03, 0.0)), _stamp=12.5,
            playback_time=lambda: 9.75)
        sp._ChildSender.publish(sender)
        field = shared.field
        assert field("seq")[0] == 6.0  # two increments: even, a reader takes it
        assert field("q").tolist() == q and field("qd").tolist() == qd and field("tcp").tolist() == tcp
        assert field("force").tolist() == force and field("status").tolist() == [7.0, 1.0, 2.0]
        assert field("q_sent").tolist() == [0.5] * 6 and field("v_sent").tolist() == [-0.5] * 6
        assert field("gripper").tolist() == [0.03, 0.0]
        assert [field(n)[0] for n in ("stamp", "play_t", "ticks", "sent", "clamped", "missed", "starved",
                                      "paused_s", "max_err", "max_gap")] == [12.5, 9.75, 11, 10, 3, 2, 1, 0.25,
                                                                            0.01, 0.004]
        assert shared.f[sp._RING0] == -7.0 and shared.f[sp._PUB - 1] == -7.0  # nothing outside the fields
        assert shared.f[sp._BEAT] > 0.0
        shared.release()
    finally:
        shm.unlink()
