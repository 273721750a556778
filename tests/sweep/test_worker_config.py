"""The local cluster's dask configuration: fork, and dask's periodic diagnostics slowed where left at defaults."""

import dask
import distributed  # noqa: F401 - its defaults join dask's configuration on import (the test may run first)

from cosim.studies.sweep import _QUIET_WORKERS, _local_worker_config


def test_the_diagnostics_run_less_often_inside_and_return_outside():
    before = {key: dask.config.get(key) for key in _QUIET_WORKERS}
    assert before == {key: default for key, (default, _) in _QUIET_WORKERS.items()}, "dask changed its defaults"
    with _local_worker_config():
        assert {key: dask.config.get(key) for key in _QUIET_WORKERS} == {k: v for k, (_, v) in _QUIET_WORKERS.items()}
        assert dask.config.get("distributed.worker.multiprocessing-method") == "fork"
    assert {key: dask.config.get(key) for key in _QUIET_WORKERS} == before


def test_a_value_the_user_chose_is_kept():
    with dask.config.set({"distributed.admin.tick.interval": "50ms", "distributed.worker.profile.enabled": True}):
        with _local_worker_config():
            assert dask.config.get("distributed.admin.tick.interval") == "50ms"  # not dask's default: kept
            # a value equal to dask's default cannot be told from the default: ours
            assert dask.config.get("distributed.worker.profile.enabled") is False
