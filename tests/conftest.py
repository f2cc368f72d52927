import os

import pytest
import torch as th

# Two cores on CI: keep torch from oversubscribing when pytest-xdist runs workers
th.set_num_threads(int(os.environ.get("SB3_CT_TEST_THREADS", "1")))


@pytest.fixture
def tiny_kwargs():
    """CTDDPG kwargs that make a run of a few hundred steps take well under a second."""
    return dict(learning_starts=50, batch_size=32, policy_kwargs=dict(net_arch=[16, 16]), seed=0)
