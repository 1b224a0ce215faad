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
