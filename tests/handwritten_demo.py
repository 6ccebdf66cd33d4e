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
