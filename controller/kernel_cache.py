"""Where numba caches the compiled kernels: one folder per version of this project's source.

numba checks a cached kernel against its own source file only. A kernel that calls a kernel of another file
(``_build_step`` inlines ``_bounds``, say) keeps its stale machine code when only the callee changes, silently.
So the cache folder is named by a hash of every source file of ``armsim.controller`` and ``armsim.sim``: any
change compiles everything once, a clean checkout of the same code reuses it. ``NUMBA_CACHE_DIR``, when set, is
used as it is.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

#: A cache folder of another source version is removed once unused for this long [s].
STALE_SECONDS = 7 * 24 * 3600

_PACKAGES = (Path(__file__).resolve().parent, Path(__file__).resolve().parent.parent / "sim")


def source_hash() -> str:
    """A short hash of the content of every ``.py`` file of the two packages."""
    digest = hashlib.sha256()
    for folder in _PACKAGES:
        for path in sorted(folder.rglob("*.py")):
            digest.update(path.relative_to(folder.parent).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _cache_root() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "armsim"


def configure() -> str | None:
    """Point numba's cache at this source version's folder (before any kernel is defined); returns it, or None
    when the user set ``NUMBA_CACHE_DIR`` or no cache folder can be written (numba then caches beside the source)."""
    if "NUMBA_CACHE_DIR" in os.environ and not os.environ.get("ARMSIM_KERNEL_CACHE"):
        return None
    root = _cache_root()
    folder = root / f"numba-{source_hash()}"
    try:
        if not folder.is_dir():
            folder.mkdir(parents=True, exist_ok=True)
            # Other versions' kernels, unused for a week (another checkout may be running its own right now).
            for stale in root.glob("numba-*"):
                if stale != folder and time.time() - stale.stat().st_mtime > STALE_SECONDS:
                    shutil.rmtree(stale, ignore_errors=True)
        os.utime(folder)  # in use
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    os.environ["ARMSIM_KERNEL_CACHE"] = str(folder)  # set by us: a new version may replace it
    if "numba" in sys.modules:  # numba already imported: its config was read; kernels defined later read this
        sys.modules["numba"].config.CACHE_DIR = str(folder)
    return str(folder)
