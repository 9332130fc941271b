import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True, scope="session")
def _torch_one_thread():
    import torch

    torch.set_num_threads(1)


#: files that take minutes (the README's commands in order; the physics run), scheduled first so that
#: pytest-xdist's workers (``--dist loadfile``: a file per worker) finish together instead of one
#: starting the longest file last
LONG_FILES = ("test_readme_usage.py", "test_cli_dynamics.py", "test_report_browser.py")


def pytest_collection_modifyitems(items: list) -> None:
    def rank(item) -> int:
        name = item.path.name
        return LONG_FILES.index(name) if name in LONG_FILES else len(LONG_FILES)

    items.sort(key=rank)  # stable: the order within each group is kept
