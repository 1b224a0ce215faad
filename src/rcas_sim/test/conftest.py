"""The Ostrava network and its lines, loaded once for the tests that need them (skip marks
stay with the tests: the data lives beside the project and may be absent)."""

from __future__ import annotations

import pytest

from rcas_common.paths import ostrava_map_path
from rcas_common.track_map import load_map
from rcas_sim.lines import city_lines


@pytest.fixture(scope='session')
def ostrava():
    track_map = load_map(ostrava_map_path())
    return track_map, city_lines(track_map)
