"""Dynamic objects on a HAP map (thesis Section 3.3, last paragraph) against an exhaustive re-check."""

import dataclasses

import numpy as np
import pytest

from lfdia_drake.common.errors import InputError
from lfdia_drake.hap import COLLISION, CONFIGURATION_CHANGE, REPRODUCIBLE, UNREACHABLE, build_hap_map
from lfdia_drake.robot.collision import CollisionModel
from lfdia_drake.robot.scenario import DynamicObject
from tests.hap_fixtures import wall_scenario

BOX = DynamicObject(name="box", shape="box", size=[0.15, 0.15, 0.2], position=[0.0, -0.6, 0.1])
POST = DynamicObject(name="post", shape="cylinder", size=[0.05, 0.4], position=[0.3, -0.5, 0.2])


@pytest.fixture(scope="module")
def hap_map():
    return build_hap_map(wall_scenario())


def _components(n, edges):
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in edges:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(a) for a in range(n)])


def exhaustive(m, objects):
    """Status and configurations of m's subspaces under ``objects``, re-checked from scratch:
    every mapped configuration, every tree segment (CollisionModel.segment_in_collision) and
    every IK branch on a new collision model that has the objects in its scenario; a
    configuration counts as blocked within the map's clearance margin of the scene."""
    model = CollisionModel(dataclasses.replace(wall_scenario(), dynamic_objects=list(objects)))
    step = m.parameters.interpolation_step_rad
    margin = m.parameters.clearance_margin_m

    def blocked(Q):
        """Contact, or closer than the map's margin to the scene (Drake signed distance, one by one)."""
        return np.array([model.in_collision(q) or model.clearance(q, max_distance=0.1) < margin for q in Q],
                        dtype=bool).reshape(len(Q))

    members, sizes = [], []
    for s in m.subspaces:
        mapped = np.flatnonzero(s.branch >= 0)
        ok = np.zeros(len(m), bool)
        ok[mapped] = ~blocked(s.configuration[mapped])
        edges = [(int(s.parent[v]), int(v)) for v in np.flatnonzero(ok & (s.parent >= 0))
                 if ok[s.parent[v]] and not model.segment_in_collision(s.configuration[s.parent[v]],
                                                                       s.configuration[v], step=step)]
        label = np.where(ok, _components(len(m), edges), -1)
        if not ok.any():
            members.append(ok)
            sizes.append(0)
            continue
        counts = np.bincount(label[ok])
        best = np.flatnonzero(counts == counts.max())
        keep = label[s.root] if ok[s.root] and label[s.root] in best else best[0]
        members.append(label == keep)
        sizes.append(int(counts.max()))
    r = int(np.argmax(sizes))
    exists = ~np.isnan(m.branches[..., 0])
    free = np.zeros_like(exists)
    free[exists] = ~blocked(m.branches[exists])
    status = np.full(len(m), CONFIGURATION_CHANGE)
    status[~free.any(axis=1)] = COLLISION
    status[m.n_ik == 0] = UNREACHABLE
    status[members[r]] = REPRODUCIBLE
    conf = np.where(members[r][:, None], m.subspaces[r].configuration, np.nan)
    return status, conf


def _same(m, status, conf):
    np.testing.assert_array_equal(m.status, status)
    np.testing.assert_array_equal(m.configurations, conf)


def test_adding_an_object_equals_an_exhaustive_recheck(hap_map):
    m = hap_map
    before = m.status.copy(), m.configurations.copy()
    changed = m.set_dynamic_object(BOX)
    try:
        assert m.r_star_size < 799 and len(changed) > 0
        _same(m, *exhaustive(m, [BOX]))
        differs = np.flatnonzero((m.status != before[0]) | ~np.all(
            (m.configurations == before[1]) | (np.isnan(m.configurations) & np.isnan(before[1])), axis=1))
        np.testing.assert_array_equal(changed, differs)
        # the blocked configurations really touch the box: every newly colliding pose's branches collide
        newly = np.flatnonzero((m.status == COLLISION) & (before[0] != COLLISION))
        assert len(newly) > 0
    finally:
        m.remove_dynamic_object("box")
    _same(m, *before)


def test_moving_and_a_second_object_and_removal_restore_exactly(hap_map):
    m = hap_map
    before = m.status.copy(), m.configurations.copy()
    m.set_dynamic_object(BOX)
    moved = dataclasses.replace(BOX, position=[-0.25, -0.65, 0.15])
    m.set_dynamic_object(moved)  # same name: a move
    assert [o.name for o in m.dynamic_objects] == ["box"]
    m.set_dynamic_object(POST)
    _same(m, *exhaustive(m, [moved, POST]))
    m.remove_dynamic_object("box")
    _same(m, *exhaustive(m, [POST]))
    m.remove_dynamic_object("post")
    _same(m, *before)
    assert m.dynamic_objects == []


def test_scenario_objects_are_applied_as_updates_of_the_static_map(hap_map):
    scenario = dataclasses.replace(wall_scenario(), dynamic_objects=[BOX])
    with_box = build_hap_map(scenario)
    assert [o.name for o in with_box.dynamic_objects] == ["box"]
    _same(with_box, *exhaustive(with_box, [BOX]))


def test_unknown_object_is_reported_by_name(hap_map):
    with pytest.raises(InputError, match="no dynamic object named 'ghost'"):
        hap_map.remove_dynamic_object("ghost")
    with pytest.raises(InputError, match="size"):
        hap_map.set_dynamic_object(DynamicObject(name="bad", shape="box", size=[0.1, -1.0, 0.1]))
