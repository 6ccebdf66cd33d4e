"""A demonstration written by hand, not by the project's generator (issue 13):
three minimum-jerk moves with pauses between them, a slow z wave on top,
a yaw that turns back and forth, 0.5 mm tracking noise; 19 s at 100 Hz."""

import numpy as np

from lfdia_drake.common import rotations as rot


def handwritten_demo(seed: int = 0):
    """``(t (n,), p (n, 3) m, q (n, 4) wxyz)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 19.0 + 1e-9, 0.01)

    def mj(s):
        s = np.clip(s, 0.0, 1.0)
        return 10 * s**3 - 15 * s**4 + 6 * s**5

    windows = [(0.5, 4.0), (6.0, 10.0), (12.0, 17.5)]
    via = np.array([[0.4, -0.2, 0.3], [0.55, 0.1, 0.15], [0.5, 0.25, 0.35], [0.3, 0.0, 0.2]])
    p = np.repeat(via[:1], len(t), axis=0)
    yaw = np.zeros(len(t))
    for k, (a, b) in enumerate(windows):
        h = mj((t - a) / (b - a))
        p = p + h[:, None] * (via[k + 1] - via[k])
        yaw += 0.4 * h * (-1) ** k
    p[:, 2] += 0.03 * np.sin(2 * np.pi * t / 7) * (t > 0.5)
    p += rng.normal(scale=5e-4, size=p.shape)
    q = rot.rotation_vector_to_quaternion(np.outer(yaw, [0, 0, 1.0]) + [np.pi, 0, 0])
    return t, p, q


def handwritten_pick_and_place(seed: int = 0, *, retreat_s: float = 3.5):
    """A pick-and-place written by hand (not the project's generator): the
    device reaches over the bench to the part, rests while the gripper
    closes, carries it in an arc to the jig, lowers it into place, rests
    while the gripper opens, rises 3 cm, rests, and retreats (the final
    reach follows the release). Minimum-jerk strokes, 0.3 mm tracking noise,
    100 Hz. Returns a Demonstration with ``device``, ``workpiece``,
    ``assembly_point`` and the gripper column."""
    from lfdia_drake.demonstration.container import BodyTrajectory, Demonstration

    rng = np.random.default_rng(seed)
    part, jig = np.array([0.55, -0.15, 0.03]), np.array([0.40, 0.20, 0.03])
    tcp_above = np.array([0.0, 0.0, 0.05])  # the TCP holds the part 5 cm above its centre
    home, end = np.array([0.30, -0.30, 0.32]), np.array([0.22, 0.02, 0.36])
    strokes = [  # (rest before, duration, goal of the device, arc height, yaw change)
        (0.8, 4.0, part + tcp_above, 0.06, 0.3),                     # reach
        (0.9, 4.5, jig + tcp_above + [0, 0, 0.03], 0.10, -0.5),      # move (carry in an arc)
        (0.6, 2.0, jig + tcp_above, 0.0, 0.0),                        # position (lower 3 cm)
        (0.9, 1.0, jig + tcp_above + [0, 0, 0.03], 0.0, 0.0),        # release (rise 3 cm)
        (0.6, retreat_s, end, 0.04, 0.4),                             # final reach
    ]
    t = np.arange(0.0, sum(a + b for a, b, *_ in strokes) + 0.8, 0.01)
    p, yaw = np.repeat(home[None], len(t), axis=0), np.zeros(len(t))
    t_k, starts, prev = 0.0, [], home
    for rest, dur, goal, arc, turn in strokes:
        t_k += rest
        starts.append((t_k, t_k + dur))
        s = np.clip((t - t_k) / dur, 0.0, 1.0)
        h = 10 * s**3 - 15 * s**4 + 6 * s**5
        p = p + h[:, None] * (goal - prev)
        p[:, 2] += arc * np.sin(np.pi * h)  # arcs vanish at both ends of their stroke
        yaw += turn * h
        prev, t_k = goal, t_k + dur
    t_close = starts[0][1] + 0.45  # mid-dwells: the part is grasped and released while the device rests
    t_open = starts[2][1] + 0.45
    carried = (t >= t_close) & (t < t_open)
    w = np.repeat(part[None], len(t), axis=0)
    w[carried] = p[carried] - tcp_above
    w[t >= t_open] = jig
    w_yaw = np.where(carried, yaw - yaw[np.searchsorted(t, t_close)], 0.0)
    w_yaw[t >= t_open] = w_yaw[np.searchsorted(t, t_open) - 1]
    noise = lambda: rng.normal(scale=3e-4, size=p.shape)  # noqa: E731
    q_dev = rot.rotation_vector_to_quaternion(np.outer(yaw, [0, 0, 1.0]) + [np.pi, 0, 0])
    q_w = rot.rotation_vector_to_quaternion(np.outer(w_yaw, [0, 0, 1.0]))
    q_jig = np.repeat([[1.0, 0, 0, 0]], len(t), axis=0)
    bodies = {"device": BodyTrajectory(p + noise(), q_dev, name="device"),
              "workpiece": BodyTrajectory(w + noise(), q_w, name="workpiece"),
              "assembly_point": BodyTrajectory(np.repeat(jig[None], len(t), axis=0) + noise(), q_jig,
                                               name="assembly_point")}
    return Demonstration(t, bodies, carried.astype(float), "tests/handwritten_demo.py pick and place")
