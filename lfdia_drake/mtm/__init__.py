"""Assembly-tailored learning (thesis Chapter 4, Sections 6.2 to 6.4): MTM-1
skills and their parameter tables (:mod:`.skills`, Tables 4.4 and B.5),
segmentation of a demonstration by distances and rules (:mod:`.segmentation`,
:mod:`.rules`) or by pauses (:mod:`.pauses`), MTM-1 times (:mod:`.times`,
Appendix C), the learned task with relocation (:mod:`.task`), learning
(:mod:`.learning`), reproduction modes and sequencing (:mod:`.reproduction`),
outputs (:mod:`.output`) and plots (:mod:`.plots`).

Poses at this layer: ``(p, q)`` tuples, p (3,) m and q (4,) (w, x, y, z),
composed with :func:`lfdia_drake.mtm.task.compose`.
"""

from lfdia_drake.mtm.learning import learn_task  # noqa: F401
from lfdia_drake.mtm.reproduction import TaskRollout, reproduce  # noqa: F401
from lfdia_drake.mtm.skills import GENERIC, SKILLS  # noqa: F401
from lfdia_drake.mtm.task import LearnedTask, Relocation, Skill, load_task, save_task  # noqa: F401
