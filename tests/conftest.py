import pytest
import torch as th

# On 2 shared cores, intra-op threads make the suite many times slower.
th.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    th.set_num_threads(1)
