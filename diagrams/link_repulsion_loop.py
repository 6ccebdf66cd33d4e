"""Wiring of the link repulsion (thesis 7.2.3) into a skill controller's Diagram.

:func:`add_link_repulsion` adds a :class:`~lfdia_drake.systems.link_repulsion.LinkRepulsionSystem`
fed by the arm's joint positions and the CDMP's error state; its term is
*added* to the end-effector coupling's ``coupling_acceleration`` at the
CDMP's input (an Adder replaces that one connection), or feeds the input
alone when the end-effector has no coupling. The skills' CDMPs thus take
the tool's deviation back by their own attractor once the links are clear.
"""

from __future__ import annotations

from pydrake.systems.primitives import Adder

from lfdia_drake.systems.link_repulsion import LinkRepulsionSystem


def add_link_repulsion(builder, link_field, *, cdmp, coupling, position_port, tau_port,
                       name: str = "link_repulsion"):
    """Add the link repulsion for ``cdmp`` (a SkillCdmpSystem or CartesianDmpSystem); returns the system.

    ``coupling``: the end-effector's SuperquadricCoupling already connected to
    ``cdmp`` (or None); ``position_port`` the joint positions (6, rad);
    ``tau_port`` the CDMP's tau (1, s).
    """
    links = builder.AddNamedSystem(name, LinkRepulsionSystem(link_field))
    builder.Connect(position_port, links.GetInputPort("position"))
    builder.Connect(cdmp.GetOutputPort("error_state"), links.GetInputPort("error_state"))
    builder.Connect(tau_port, links.GetInputPort("tau"))
    target = cdmp.GetInputPort("coupling_acceleration")
    if coupling is None:
        builder.Connect(links.GetOutputPort("coupling_acceleration"), target)
        return links
    source = coupling.GetOutputPort("coupling_acceleration")
    builder.Disconnect(source, target)
    total = builder.AddNamedSystem(f"{name}.sum", Adder(2, 6))
    builder.Connect(source, total.get_input_port(0))
    builder.Connect(links.GetOutputPort("coupling_acceleration"), total.get_input_port(1))
    builder.Connect(total.get_output_port(), target)
    return links
