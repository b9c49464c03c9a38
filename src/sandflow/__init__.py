"""sandflow: free-flowing granular material on a MAC grid (Narain, Golas & Lin 2010)."""
import os as _os

# The solvers' vector work is in single-threaded Numba loops; the few BLAS calls left are small.
# A multi-threaded BLAS spin-waits for its threads, which on a busy machine turned a 3 us dot
# product into 8 ms (measured on 2 cores shared with other jobs), so ask for one thread unless
# the user chose otherwise. This only takes effect when sandflow is imported before NumPy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"


def kernel_cache_dir(package_dir=None):
    """Where Numba caches sandflow's compiled kernels: a directory named by a hash of the
    modules that define kernels (those that import numba), under the package's __pycache__
    (or ~/.cache/sandflow where that is not writable).

    Numba keys a cached function on its own source file only, so a kernel compiled into a
    caller of another module kept the callee's old code after the callee's file changed
    (measured: ``qp_kernels.cone_apply_into`` ran the old ``box_to_cone_into`` even with
    qp_kernels.py touched). A directory per version of the kernel sources cannot serve stale
    code; the other versions' directories are removed."""
    import hashlib
    from pathlib import Path
    root = Path(package_dir or __file__).resolve()
    root = root if root.is_dir() else root.parent
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"import numba" in text:
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + text)
    base = root / "__pycache__" / "numba"
    if not _os.access(root, _os.W_OK):
        base = Path.home() / ".cache" / "sandflow" / "numba"
    return base / digest.hexdigest()[:16]


KERNEL_CACHE_DIR = None
"""The directory ``_use_kernel_cache_dir`` pointed Numba at (None: the user's NUMBA_CACHE_DIR
or Numba's default)."""


def _use_kernel_cache_dir():
    """Point Numba's cache at ``kernel_cache_dir()`` unless the user set NUMBA_CACHE_DIR."""
    import sys
    global KERNEL_CACHE_DIR
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return
    try:
        path = kernel_cache_dir()
        for old in path.parent.glob("*") if path.parent.is_dir() else ():
            if old.name != path.name and old.is_dir():
                import shutil
                shutil.rmtree(old, ignore_errors=True)
    except OSError:         # unreadable sources or cache: Numba's own default
        return
    _os.environ["NUMBA_CACHE_DIR"] = KERNEL_CACHE_DIR = str(path)
    if "numba" in sys.modules:      # imported before sandflow: its config has been read
        sys.modules["numba"].config.CACHE_DIR = str(path)


_use_kernel_cache_dir()
