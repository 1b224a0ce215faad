"""Where a package's shared files are: its installed share/ directory, else the source tree."""

from __future__ import annotations

from pathlib import Path


def share_file(package: str, relative: str) -> Path:
    """Path of ``share/<package>/<relative>`` (``src/<package>/<relative>`` uninstalled)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(package)) / relative
        if path.exists():
            return path
    except (ImportError, LookupError, OSError, ValueError):
        pass  # not installed or no ament index in this environment: the source tree
    return Path(__file__).resolve().parents[2] / package / relative


def shared_data_dir() -> Path:
    """The third-party data kept beside the project (``../shared/data``), never inside it.

    RCAS_SHARED_DATA names it (scripts/env.sh sets it); otherwise it is looked
    for beside the working directory.
    """
    import os

    env = os.environ.get('RCAS_SHARED_DATA')
    if env:
        return Path(env)
    return Path.cwd().resolve().parent / 'shared' / 'data'


OSTRAVA_RUNNING_SIDE = 'right'   # Ostrava's trams keep right on double-track streets


def ostrava_map_path() -> Path:
    """The Ostrava tram network from OpenStreetMap (ODbL), if it is there."""
    return shared_data_dir() / 'osm-ostrava-tram' / 'cz-ostrava-tram.geojson'
