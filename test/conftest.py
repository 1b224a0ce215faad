from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='session')
def bags_dir() -> Path:
    return ROOT / 'bags'


@pytest.fixture(scope='session', autouse=True)
def _own_dds_domain():
    # Keep this run's graphs apart from anything else on the machine.
    from rcas_common.testing import domain_for_this_process

    os.environ['ROS_DOMAIN_ID'] = str(domain_for_this_process())
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


SKIP = {'.git', '.venv', 'build', 'install', 'log', '.pytest_cache', '__pycache__'}


def _tree() -> set[Path]:
    """Every file of the checkout but the build, the venv and caches."""
    out: set[Path] = set()
    for dirpath, dirnames, filenames in os.walk(ROOT):
        dirnames[:] = [d for d in dirnames if d not in SKIP]
        out.update(Path(dirpath, f) for f in filenames)
    return out


@pytest.fixture(scope='session', autouse=True)
def _nothing_written_into_the_tree(tmp_path_factory):
    """The graphs write relative outputs (the driver alert's out/alerts tones) into the
    current directory: the tests run in a scratch one, and the run fails if a file
    appeared inside the source tree all the same."""
    before = _tree()
    old = os.getcwd()
    os.chdir(tmp_path_factory.mktemp('cwd'))
    yield
    os.chdir(old)
    new = sorted(str(p.relative_to(ROOT)) for p in _tree() - before)
    assert not new, f'tests wrote into the source tree: {new[:10]}'
