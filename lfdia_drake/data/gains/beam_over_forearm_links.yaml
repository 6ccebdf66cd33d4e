# Link repulsion gains of the scenario beam_over_forearm (issue 23, item 1),
# for `lfdia reproduce ... --link-repulsion` (format in docs/formats.md,
# "Link gains YAML"). Per obstacle superquadric of the scenario: the thesis'
# eq. 5.19/5.20 repulsive gains, applied to every link's distance as a
# function of the tool pose (lam per CDMP dimension x, y, z, then the three
# rotational ones). 0.3 keeps the forearm's superquadric ~2 cm off the bar
# (1.0 and more also clear it but damp the reach's last centimetres so much
# that it times out: the repulsion is viscous, proportional to the speed).
schema: {name: lfdia.link_gains, version: 1}
links: [upper_arm, forearm, wrist]
distance: exact
obstacles:
  bar:
    lam: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3]
    iota: 1.0
    eta: 1.0
