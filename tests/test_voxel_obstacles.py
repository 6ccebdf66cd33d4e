"""The complement of R* as obstacles of the skills' scenes (thesis 6.4; issue 19 item 3)."""

from types import SimpleNamespace

import numpy as np
import pytest

from lfdia_drake.hap.voxel_obstacles import VOXEL_GAINS, grid_step, merge_cells, obstacle_cells

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool z pointing down (180 deg about x)
TILT = np.array([0.0, 0.923879533, 0.0, 0.382683432])  # 45 deg away from DOWN


def fake_map(cells, outside, *, orientations=(DOWN,), outside_orientation=0, frame="workpiece"):
    """A HAP-map stand-in: every cell with every orientation; ``outside`` cells (indices) are out of
    R* for orientation ``outside_orientation`` only."""
    P, Q, inside = [], [], []
    for c, p in enumerate(cells):
        for o, q in enumerate(orientations):
            P.append(p)
            Q.append(q)
            inside.append(not (c in outside and o == outside_orientation))
    return SimpleNamespace(positions=np.array(P, float), quaternions=np.array(Q, float),
                           in_r_star=np.array(inside), task_space=SimpleNamespace(frame=frame))


def grid(nx, ny, nz, step=0.1, origin=(0.0, 0.0, 0.0)):
    return np.array([[origin[0] + i * step, origin[1] + j * step, origin[2] + k * step]
                     for k in range(nz) for j in range(ny) for i in range(nx)])


def test_merged_boxes_cover_exactly_the_cells_with_table_b5_gap():
    step = np.array([0.1, 0.1, 0.1])
    # an L of 3 cells in a row plus one above the first: at most 2 boxes
    cells = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0, 0, 0.1]])
    boxes = merge_cells(cells, step)
    assert len(boxes) == 2 and sum(b.cells for b in boxes) == 4
    covered = set()
    for b in boxes:
        n = np.round((b.upper - b.lower) / step).astype(int) + 1
        assert b.cells == int(np.prod(n))
        for idx in np.ndindex(*n):
            covered.add(tuple(np.round((b.lower + step * np.array(idx)) / 0.1).astype(int)))
    assert covered == {tuple(c) for c in np.round(cells / 0.1).astype(int)}
    row = next(b for b in boxes if b.cells == 3).superquadric(step, name="v")
    # three 0.1 m cells span 0.3 m; Table B.5's voxel (radius 0.04 on the 0.1 grid) leaves 1 cm per side
    assert row.radii == pytest.approx([0.14, 0.04, 0.04])
    assert row.p_WS == pytest.approx([0.1, 0.0, 0.0])
    assert row.eps == pytest.approx([0.1, 0.1])


def test_a_2x2x2_block_is_one_box():
    boxes = merge_cells(grid(2, 2, 2), np.full(3, 0.1))
    assert len(boxes) == 1 and boxes[0].cells == 8
    assert grid_step(grid(3, 2, 2, step=0.1)) == pytest.approx([0.1, 0.1, 0.1])


def test_cells_near_the_path_outside_r_star_in_the_paths_orientation():
    cells = grid(5, 1, 1)
    m = fake_map(cells, outside={1, 4}, orientations=(DOWN, TILT), outside_orientation=0)
    path = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.02], [0.2, 0.0, 0.0]])
    found = obstacle_cells(m, path, np.tile(DOWN, (3, 1)), near_m=0.15)
    # cell 1 is on the path; cell 4 (x = 0.4) is 0.2 m from it
    assert found.tolist() == [[0.1, 0.0, 0.0]]
    # a path carrying the other orientation sees those cells in R*
    assert len(obstacle_cells(m, path, np.tile(TILT, (3, 1)), near_m=0.15)) == 0


@pytest.fixture(scope="module")
def learned():
    from lfdia_drake.data import example_path
    from lfdia_drake.demonstration.csv_format import read_demonstration
    from lfdia_drake.mtm.learning import learn_task
    from lfdia_drake.mtm.reproduction import reproduce
    from lfdia_drake.robot.collision import CollisionModel
    from lfdia_drake.robot.scenario import load_builtin_scenario

    task = learn_task(read_demonstration(example_path("pick_and_place.csv")), segmentation="auto")
    scenario = load_builtin_scenario("pick_place_example")
    kin = CollisionModel(scenario).kinematics
    return task, scenario, kin, reproduce(task, mode="industrial")


def _map_around_the_move(task, kin, plain):
    """A map whose cells cover the plain path (map frame 'workpiece'); the cell nearest to the
    move's midpoint is outside R*."""
    from lfdia_drake.apps.reproduce_job import map_frame_poses

    p, _ = map_frame_poses(plain, kin, "workpiece")
    lo = np.floor(p.min(axis=0) / 0.1) * 0.1
    n = np.ceil((p.max(axis=0) - lo) / 0.1).astype(int) + 1
    cells = grid(*n, origin=lo)
    move = next(k for k, s in enumerate(task.skills) if s.role == "move")
    mid = p[plain.skill_index == move][len(p[plain.skill_index == move]) // 2]
    bad = int(np.argmin(np.linalg.norm(cells - mid, axis=1)))
    return fake_map(cells, outside={bad}), cells[bad], move


def test_voxel_obstacles_are_in_the_coupled_scene_and_absent_without_a_map(learned):
    from lfdia_drake.apps.example_job import example_scenes
    from lfdia_drake.apps.reproduce_job import voxel_coupling
    from lfdia_drake.diagrams.closed_loop_plan import plan_task
    from lfdia_drake.diagrams.skill_controller import build_skill_controller

    task, scenario, kin, plain = learned
    hap_map, bad_cell, move = _map_around_the_move(task, kin, plain)
    field, scenes, skill_scenes = example_scenes(task, scenario, kin)
    voxels, scenes2, skill_scenes2 = voxel_coupling(task, scenario, kin, hap_map, plain, scenes, skill_scenes,
                                                    gains=VOXEL_GAINS)
    assert voxels is not None and len(voxels.names) >= 1
    centres = np.array([s.shape.p_WS for s in voxels.field.shapes])
    assert np.min(np.linalg.norm(centres - bad_cell, axis=1)) < 0.051  # the red cell is one of the boxes
    # no ee_voxels in this scenario: Table B.5's cube at the map frame, in every skill
    assert sorted(voxels.skills) == list(range(len(task.skills)))
    taus = [s.dmp.tau for s in task.skills]
    X_FT = kin.tool_transform("tcp")
    plan = plan_task(task, taus=taus, field=field, scenes=scenes2, skill_scenes=skill_scenes2, X_FT=X_FT,
                     voxels=voxels)
    diagram, parts = build_skill_controller(plan)
    vc = diagram.GetSubsystemByName("voxel_coupling")
    assert set(voxels.names) <= set(vc.names)
    scene_of_move = plan.steps[move].scene
    assert set(vc.scenes[scene_of_move].enabled) == set(voxels.names)
    # the voxel term reaches the CDMP: through an adder with the main coupling
    assert diagram.GetSubsystemByName("coupling_acceleration_sum") is not None
    # without the map: no voxel coupling in the Diagram
    plain_plan = plan_task(task, taus=taus, field=field, scenes=scenes, skill_scenes=skill_scenes, X_FT=X_FT)
    names = [s.get_name() for s in build_skill_controller(plain_plan)[0].GetSystems()]
    assert "voxel_coupling" not in names and plain_plan.voxel_field is None


def test_voxel_term_pushes_the_numpy_reproduction(learned):
    """With the voxels' coupling the move's path changes near the red cell (Table B.5: along z)."""
    from lfdia_drake.apps.example_job import example_scenes
    from lfdia_drake.apps.reproduce_job import voxel_coupling
    from lfdia_drake.diagrams.closed_loop_plan import numpy_couplings
    from lfdia_drake.mtm.reproduction import reproduce

    task, scenario, kin, plain = learned
    hap_map, _, move = _map_around_the_move(task, kin, plain)
    field, scenes, skill_scenes = example_scenes(task, scenario, kin)
    strong = {"lam": [0.0, 0.0, 50.0, 0.0, 0.0, 0.0], "iota": 1.0, "eta": 1.0}
    voxels, scenes2, skill_scenes2 = voxel_coupling(task, scenario, kin, hap_map, plain, scenes, skill_scenes,
                                                    gains=strong)
    without = reproduce(task, mode="industrial", couplings=numpy_couplings(field, scenes, skill_scenes))
    with_voxels = reproduce(task, mode="industrial", couplings=numpy_couplings(field, scenes2, skill_scenes2, voxels))
    a, b = without.positions[without.skill_index == move], with_voxels.positions[with_voxels.skill_index == move]
    n = min(len(a), len(b))
    assert np.abs(a[:n, 2] - b[:n, 2]).max() > 1e-3
    assert np.abs(a[:n, :2] - b[:n, :2]).max() < np.abs(a[:n, 2] - b[:n, 2]).max()  # z-only repulsion


def test_in_region_fraction_is_measured_in_the_maps_frame(learned):
    from lfdia_drake.diagrams.verification import _map_frame_path

    _, _, kin, _ = learned
    q = np.array([[0.1, -1.4, 1.5, -1.7, -1.57, 0.2], [0.3, -1.2, 1.3, -1.6, -1.5, 0.0]])
    m = SimpleNamespace(task_space=SimpleNamespace(frame="workpiece"))
    p, _ = _map_frame_path(m, kin, q)
    for qi, pi in zip(q, p):
        X = kin.fk(qi, "flange")  # the workpiece frame: 0.27 m along the flange's z (scenario workpiece_offset)
        assert pi == pytest.approx(X.translation() + 0.27 * X.rotation().matrix()[:, 2], abs=1e-9)
