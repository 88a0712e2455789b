"""Scale-out: a local Dask cluster gives the local pool's results; FMUs are
shipped to the workers; a worker that dies costs only its item."""
import json
import os

import pytest

from orchestrator.studies.design_eval import EvalSpec, evaluate_task
from orchestrator.studies.scaleout import DaskExecutor, PoolExecutor, SerialExecutor, make_executor

from conftest import run_cli

pytestmark = pytest.mark.slow  # system-level: FMU runs (fast tier: -m 'not slow')


def _strip(res):
    return {k: v for k, v in res.items() if k != "wall_s"}


def _same(a, b):
    """Equal, floats to 1e-12 relative: Dask workers run numpy's BLAS on one thread
    (OMP_NUM_THREADS=1), which changes the last bits of the linear screen's products."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float):
        return a == pytest.approx(b, rel=1e-12, abs=1e-15)
    return a == b


def _items():
    fmu = EvalSpec(isolator="Damped", roads=("gravel",), duration=1.5, backend="fmu")
    lin = EvalSpec(isolator="TwoStage", roads=("gravel", "asphalt"), duration=2.0,
                   backend="linear")
    return [({"Isolator.kz": 4000.0, "Isolator.cz": 300.0}, fmu),
            ({"Isolator.kz": 20000.0, "Isolator.cz": 900.0}, fmu),
            ({"Isolator.kz": 9000.0, "Isolator.mount4_active": 0}, fmu),
            ({"Isolator.kz": 15000.0, "Isolator.k2": 20000.0}, lin)]


def _where(item, fmu_paths):
    return {k: str(v) for k, v in (fmu_paths or {}).items()}, os.getpid()


def test_dask_cluster_equals_local_pool(fmu_paths, tmp_path):
    import distributed
    items = _items()
    with PoolExecutor(2, fmu_paths) as pool:
        local = pool.map(evaluate_task, items)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ex = DaskExecutor(client, fmu_paths)
        assert ex.jobs == 2 and "Dask" in ex.describe()
        remote = ex.map(evaluate_task, items)
        shipped = ex.map(_where, [None, None])
        # the CLI's --scheduler: a screened NSGA-II run, its FMU re-run on the cluster
        p = run_cli("optimize", "--var", "kz=2500:20000", "--var", "cz=100:2000", "--pop", "4",
                    "--gens", "1", "--duration", "2", "--screen", "linear", "--rerun", "1",
                    "--max-static-mm", "150", "--scheduler", cluster.scheduler_address,
                    "--out", str(tmp_path / "opt"), "--json")
    assert [r["ok"] for r in local] == [True, True, True, True]
    assert [_strip(r) for r in remote[:3]] == [_strip(r) for r in local[:3]]  # FMU: bitwise
    assert _same(_strip(remote[3]), _strip(local[3]))
    # the workers ran their own copies of the FMUs, written from the shipped bytes
    for paths, pid in shipped:
        assert pid != os.getpid() and set(paths) == set(fmu_paths)
        assert all("stretcher-fmi-shipped" in p for p in paths.values())
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["executor"].startswith("Dask cluster at tcp://")
    assert [b["fmu"]["ok"] for b in rep["best"] if b["fmu"]] == [True]


def _dies_once(item, fmu_paths):
    marker, value = item
    if value == "die" and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(3)  # a native crash in a worker
    return value


def test_pool_survives_a_dying_worker(tmp_path):
    items = [(str(tmp_path / "m"), v) for v in ("a", "die", "b", "c")]
    with PoolExecutor(2, {}) as pool:
        assert pool.map(_dies_once, items) == ["a", "die", "b", "c"]


def test_serial_pool_and_factory():
    assert isinstance(make_executor(1, fmu_paths={}), SerialExecutor)
    with make_executor(2, fmu_paths={}) as ex:
        assert isinstance(ex, PoolExecutor)
        assert ex.map(_where, [1, 2, 3], fmus=False)[0][0] == {}
    from stretcher_fmi.errors import InputError
    with pytest.raises(InputError):
        make_executor(0)
