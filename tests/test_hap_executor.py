"""HAP builds through a process pool and a Dask LocalCluster give the same map as in-process."""

import numpy as np
import pytest

from lfdia_drake.hap import build_hap_map
from lfdia_drake.hap.executor import DaskHapExecutor, ProcessPoolHapExecutor, SerialExecutor
from tests.hap_fixtures import small_wall_scenario


@pytest.fixture(scope="module")
def serial_map():
    return build_hap_map(small_wall_scenario(), executor=SerialExecutor())


def _assert_identical(a, b):
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.configurations, b.configurations)
    np.testing.assert_array_equal(a.branches, b.branches)
    assert len(a.subspaces) == len(b.subspaces)
    for s, t in zip(a.subspaces, b.subspaces):
        np.testing.assert_array_equal(s.configuration, t.configuration)
        np.testing.assert_array_equal(s.parent, t.parent)
        assert s.root == t.root and s.objective == t.objective


def test_process_pool_gives_the_same_map(serial_map):
    with ProcessPoolHapExecutor(2) as ex:
        stages = []
        pooled = build_hap_map(small_wall_scenario(), executor=ex, progress=lambda s, d, n: stages.append(s))
    _assert_identical(serial_map, pooled)
    assert stages[0] == "ik" and "subspace 1" in stages


def test_interrupt_stops_the_pool_cleanly():
    ex = ProcessPoolHapExecutor(2)

    def stop(stage, done, total):
        if stage.startswith("subspace"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_hap_map(small_wall_scenario(), executor=ex, progress=stop)
    ex.close()  # returns: pending tasks were cancelled


def test_dask_local_cluster_gives_the_same_map(serial_map, tmp_path):
    distributed = pytest.importorskip("distributed")
    from pydrake.common.yaml import yaml_dump_typed

    from lfdia_drake.cli import main
    from lfdia_drake.hap import HapMap

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.7",
                                  scheduler_port=0, dashboard_address="127.0.0.7:0") as cluster:
        with distributed.Client(cluster) as client:
            ex = DaskHapExecutor(client=client)
            assert ex.workers == 2
            _assert_identical(serial_map, build_hap_map(small_wall_scenario(), executor=ex))
            # the command line through the scheduler's address
            scenario_file = tmp_path / "small.yaml"
            scenario_file.write_text(yaml_dump_typed(small_wall_scenario()))
            out = tmp_path / "map.npz"
            assert main(["hap", "--scenario", str(scenario_file), "--out", str(out),
                         "--scheduler", cluster.scheduler_address]) == 0
    _assert_identical(serial_map, HapMap.load(out, scenario=small_wall_scenario()))


def test_unreachable_scheduler_is_a_clear_error(capsys):
    from lfdia_drake.cli import main

    assert main(["hap", "--scenario", "chapter3_wall", "--out", "/tmp/never.npz",
                 "--scheduler", "tcp://127.0.0.7:9"]) == 2
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.7:9" in capsys.readouterr().err


def test_the_command_line_builds_small_maps_in_this_process(monkeypatch):
    """`lfdia hap` without --workers: one process below POOL_MIN_POSES poses (chapter3_wall's 1,400),
    a pool per core above it; the pose count covers every nominal direction of the scenario."""
    from lfdia_drake.cli.hap_commands import _pose_count
    from lfdia_drake.hap.executor import POOL_MIN_POSES, default_workers
    from lfdia_drake.robot.scenario import load_builtin_scenario

    monkeypatch.setattr("os.cpu_count", lambda: 2)
    wall = load_builtin_scenario("chapter3_wall")
    ts = wall.task_space
    assert _pose_count(wall) == len(ts.positions()) * len(ts.quaternions()) < POOL_MIN_POSES
    assert default_workers(_pose_count(wall)) == 1
    assert default_workers(POOL_MIN_POSES) == 2
