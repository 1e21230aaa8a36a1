"""Where the package's data lives: `config/` in a source checkout, or share/omx_control/config
when installed by colcon."""
from __future__ import annotations

from pathlib import Path

_SOURCE_CONFIG = Path(__file__).resolve().parent.parent / "config"


def config_dir() -> Path:
    """The config/ directory (robots/, servos/, gains/)."""
    if _SOURCE_CONFIG.is_dir():
        return _SOURCE_CONFIG
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError as exc:  # pragma: no cover - only without a source tree and without ament
        raise FileNotFoundError(f"omx_control config/ not found at {_SOURCE_CONFIG}") from exc
    return Path(get_package_share_directory("omx_control")) / "config"


def config_path(*parts: str) -> Path:
    """Path of a file under config/, e.g. config_path('robots', 'omx_x.yaml')."""
    return config_dir().joinpath(*parts)
