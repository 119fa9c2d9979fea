import numpy as np
import pytest

from adaptarm.experiments import build_scenario, ge1997_config, run_scenario


@pytest.fixture(scope="session")
def paper_runs():
    """Both cases of the paper's study, full 10 s horizon at dt = 1 ms (run once per session)."""
    out = {}
    for name, case in (("nonadaptive", 1), ("adaptive", 2)):
        out[name] = run_scenario(build_scenario(ge1997_config(case)))
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
