"""Shared test settings."""

import pytest
import torch

# Files in the order xdist hands them to its 2 workers (`--dist loadfile --no-loadscope-reorder`, README):
# the longest first, so the short files fill in the end of both workers' runs. xdist's default order (most
# tests first) starts the one-test, 4-minute CLI journey last and leaves one worker idle for minutes.
# Measured with `pytest -n 2 --dist loadfile --durations=0` on 2 cores; the files not named follow.
LONGEST_FIRST = (
    "test_lerobot_cli_state.py",
    "test_lerobot_cli.py",
    "test_hub_cache.py",
    "test_preflight.py",
    "test_env.py",
    "test_collect.py",
    "test_baselines.py",
    "test_perception_probe.py",
    "test_report_page.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file keeps its order


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """One intra-op thread: on a shared 2-core machine OpenMP spinning makes 2 threads up to 50x slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
