"""What the guidance view puts on the screen, without a screen (thesis Section 3.4).

:class:`RenderedFrame` is exactly what an operator sees in one frame of
the view (``lfdia_drake.apps.gui.view.GuidanceView``): the red voxel boxes
drawn for the device's current pose (centres, m, and one edge length),
which of them are faded, and whether the device's arrow is luminous red.
It carries no HAP status, no R* membership, no configuration.

:class:`HeadlessView` renders frames with the rule the Meshcat view uses
(:func:`render_activation`: the activation of
:func:`lfdia_drake.guidance.voxels.activate` with the fade measured from
the device's grid cell), so a simulated operator can look at the view the
way a person does: hold the device somewhere, in some orientation, and
look. Its only public method is :meth:`HeadlessView.look`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lfdia_drake.guidance.voxels import Activation, VoxelMap, VoxelRule, activate, forward_axis, snap_to_grid


def render_activation(voxels: VoxelMap, rule: VoxelRule, p_WD, q_WD, *, snap_fade: bool = True) -> Activation:
    """The activation the view draws for device pose (p_WD m, q_WD w x y z)."""
    fade_origin = snap_to_grid(voxels, p_WD) if snap_fade else None
    return activate(voxels, p_WD, forward_axis(q_WD), rule, fade_origin=fade_origin)


@dataclasses.dataclass(frozen=True, eq=False)
class RenderedFrame:
    """One frame of the guidance view as seen.

    ``red_centres`` (k, 3) m, W, of the red boxes drawn; ``faded`` (k,)
    bool, drawn in the faint colour; ``voxel_size`` box edge, m;
    ``alert`` the arrow is luminous red.
    """

    red_centres: np.ndarray
    faded: np.ndarray
    voxel_size: float
    alert: bool

    def device_in_red(self, p_WD) -> bool:
        """Whether the point p_WD (m) lies in a drawn red box (what the eye sees of the arrow's tip)."""
        if not len(self.red_centres):
            return False
        return bool(np.any(np.all(np.abs(self.red_centres - np.asarray(p_WD, float)) <= 0.5 * self.voxel_size + 1e-9,
                                  axis=1)))


class HeadlessView:
    """The guidance view's frames for any device pose, without Meshcat.

    Parameters
    ----------
    voxels : VoxelMap
        The map's poses as voxels (as given to ``GuidanceView``).
    rule : VoxelRule
        Activation parameters.
    """

    def __init__(self, voxels: VoxelMap, rule: VoxelRule = VoxelRule(), *, snap_fade: bool = True):
        self._voxels, self._rule, self._snap_fade = voxels, rule, snap_fade

    def look(self, p_WD, q_WD) -> RenderedFrame:
        """The frame shown with the device at p_WD (m) in orientation q_WD (w, x, y, z)."""
        a = render_activation(self._voxels, self._rule, p_WD, q_WD, snap_fade=self._snap_fade)
        idx = a.active
        return RenderedFrame(red_centres=self._voxels.centres[idx].copy(), faded=np.isin(idx, a.faded),
                             voxel_size=self._voxels.size, alert=a.alert)
