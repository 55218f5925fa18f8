import os
from pathlib import Path

import pytest
import torch as th

# Small matrix products on these 2-core machines are much slower with 2 BLAS threads than with 1 (measured):
# the suite runs single-threaded, as the benchmarks do.
th.set_num_threads(1)

# pyswarms (the reference PSO) reconfigures logging each time an optimizer is built: its default configuration closes
# every handler there is, among them the one absl (imported by dm_control) keeps on the stream that pytest captured
# stderr into, which closes pytest's capture for every later test of the process ("lost sys.stderr"), and it writes
# report.log into the working folder. Its LOG_CFG file is used instead: a configuration that changes nothing.
os.environ.setdefault("LOG_CFG", str(Path(__file__).with_name("pyswarms_logging.yml")))


def module_fixture_group(item: pytest.Item) -> str | None:
    """``<module>::<fixture>`` for the first module-scoped fixture of its own module that ``item`` uses, else ``None``.

    Under pytest-xdist (``make test``: ``-n 2 --dist loadgroup``) the tests of one group run in one worker, so that a
    module fixture (a set of trainings that several tests read) is built once, not once in each worker."""
    info = getattr(item, "_fixtureinfo", None)
    module = item.nodeid.split("::", 1)[0]
    if info is None:
        return None
    for name in info.names_closure:
        definitions = info.name2fixturedefs.get(name) or ()
        if any(d.scope == "module" and d.baseid == module for d in definitions):
            return f"{module}::{name}"
    return None


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = module_fixture_group(item)
        if group is not None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(group))
    if th.cuda.is_available():
        return
    skip_gpu = pytest.mark.skip(reason="needs a CUDA device")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip_gpu)
