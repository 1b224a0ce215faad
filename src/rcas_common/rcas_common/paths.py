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
