"""numba's on-disk kernel cache, kept honest across files.

numba caches a compiled function keyed on its own source file's timestamp only. A kernel that inlines kernels of
other modules (the plant's integrator calls the model's forward dynamics; the tuner's rollout calls the model, the
law and the servo) would run stale machine code after one of those files changed. `drop_stale_kernel_cache`
keeps a stamp of the dependencies beside the cache and deletes the module's cache files when it changes.
"""
from __future__ import annotations

import os
from pathlib import Path


def drop_stale_kernel_cache(module_file, dependencies) -> None:
    """Delete `module_file`'s numba cache files (``__pycache__/<stem>.*.nbi|nbc``) when the modification time or
    size of any file in `dependencies` changed since the last call; call at import, before the kernels are used.
    A read-only install is left alone (numba then falls back to its own cache locations)."""
    module_file = Path(module_file)
    cache_dir = module_file.with_name("__pycache__")
    stem = module_file.stem
    try:
        stamp = " ".join(f"{os.stat(f).st_mtime_ns}:{os.stat(f).st_size}" for f in dependencies)
        marker = cache_dir / f"{stem}.model_stamp"
        if marker.is_file() and marker.read_text() == stamp:
            return
        for path in cache_dir.glob(f"{stem}.*.nb[ic]"):
            path.unlink()
        cache_dir.mkdir(exist_ok=True)
        marker.write_text(stamp)
    except OSError:
        pass
