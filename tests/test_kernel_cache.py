"""quadctl's numba kernels are cached inside the package (``quadctl/_kernels``), keyed by each source file's
content, so the kernels a wheel's build compiled (``setup.py``) are found wherever the wheel is installed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# Records in ``seen`` whether numba compiled anything (a kernel loaded from its cache does not).
_LISTEN = (
    "from numba.core import event\n"
    "seen = []\n"
    "class L(event.Listener):\n"
    "    def on_start(self, ev): seen.append(1)\n"
    "    def on_end(self, ev): pass\n"
    "event.register('numba:compile', L())\n"
)
_RUN = (
    "import numpy as np, quadctl.metrics as m\n"
    + _LISTEN
    + "m.limit_fraction(np.ones((5, 4)), np.zeros(4), np.full(4, 2.0))\n"
    "print('compiled' if seen else 'cached')\n"
)


def _copy(dst: Path) -> Path:
    shutil.copytree(ROOT / "quadctl", dst / "quadctl", ignore=shutil.ignore_patterns("__pycache__", "_kernels"))
    return dst


def _run(where: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(where)
    out = subprocess.run([sys.executable, "-c", _RUN], env=env, cwd=where, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def test_kernels_compiled_in_one_copy_of_the_package_load_in_another(tmp_path: Path) -> None:
    """A build compiles in its build folder and the install runs from site-packages: the kernels move
    with the package (the second copy, at another path, loads them without compiling)."""
    first = _copy(tmp_path / "build")
    assert _run(first) == "compiled"
    kernels = first / "quadctl" / "_kernels"
    assert any(kernels.rglob("*.nbi")) and any(kernels.rglob("*.nbc"))
    second = _copy(tmp_path / "site")
    shutil.copytree(kernels, second / "quadctl" / "_kernels")
    assert _run(second) == "cached"
    # A changed source file is a different key: its kernels compile again, never run stale.
    metrics = second / "quadctl" / "metrics.py"
    metrics.write_text(metrics.read_text() + "\n# changed\n")
    assert _run(second) == "compiled"


def test_the_warm_up_marker_names_the_kernel_sources_and_a_present_one_skips_the_compile(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """``python -m quadctl._warm`` (the build's and the suite's compile ahead) skips only where its marker for
    these kernel sources and this CPU is in the cache folder in force."""
    import quadctl._numba as shim
    import quadctl._warm as warm

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    here = warm.marker()
    assert os.path.dirname(here) == str(tmp_path)
    monkeypatch.setattr(shim, "_kernel_sources_digest", lambda: "f" * 64)
    assert warm.marker() != here  # an edited kernel source is a new marker

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("compiled although the marker was there")

    Path(warm.marker()).touch()
    monkeypatch.setattr(subprocess, "Popen", refuse)
    assert warm.main([]) == 0


def test_the_warm_up_adopts_an_installed_package_s_kernels_only_under_its_own_marker(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """CI installs the wheel (whose build compiled the kernels) and tests the checkout: the warm-up copies the
    installed kernels where they carry this checkout's marker, and compiles where they do not."""
    import quadctl._warm as warm

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    installed = tmp_path / "site" / "quadctl" / "_kernels"
    (installed / "sim").mkdir(parents=True)
    (installed / "sim" / "kernel.fly-1.py311.nbi").write_text("index")
    monkeypatch.setattr(warm, "_installed_kernels", lambda: [str(tmp_path / "elsewhere"), str(installed)])
    started: list[list[str]] = []

    class Done:
        def __init__(self, args: list[str]) -> None:
            started.append(args)

        def wait(self) -> int:
            return 0

    monkeypatch.setattr(subprocess, "Popen", Done)
    (installed / "warm-0000000000000000-othercpu").touch()  # another build's marker
    assert warm.main([]) == 0 and len(started) == len(warm._PARTS)  # compiled
    Path(warm.marker()).unlink()
    started.clear()
    (installed / os.path.basename(warm.marker())).touch()
    assert warm.main([]) == 0 and started == []  # adopted, not compiled
    assert (tmp_path / "cache" / "sim" / "kernel.fly-1.py311.nbi").read_text() == "index"
    assert os.path.exists(warm.marker())


def test_every_file_that_defines_a_kernel_is_in_the_cache_key(tmp_path: Path, monkeypatch: Any) -> None:
    """A kernel inlines the kernels it calls from other files, so the cache key is every kernel source
    together: an edit to any file that defines one (with ``@compiled``, ``@released``, ``@leaf`` or
    ``compiled(...)``) must change it, or a stale kernel would load."""
    import re

    import quadctl._numba as shim

    package = _copy(tmp_path) / "quadctl"
    monkeypatch.setattr(shim, "_PACKAGE", str(package))
    digest = shim._kernel_sources_digest.__wrapped__
    defines = re.compile(rb"^@(compiled|released|leaf)\b|^\w+ = compiled\(", re.M)
    files = [p for p in sorted(package.rglob("*.py")) if defines.search(p.read_bytes())]
    assert package / "sim" / "result.py" in files and len(files) >= 8, files
    before = digest()
    for path in files:
        path.write_bytes(path.read_bytes() + b"\n# edited\n")
        after = digest()
        assert after != before, path
        before = after


_LOAD_THEN_COMPILE = (
    "import sys, numpy as np, quadctl.metrics as m\n"
    + _LISTEN
    + "u = np.array([[0.5, 3.0, 1.0, 1.0], [1.5, 1.0, 1.0, 1.0]])\n"
    "print(m.limit_fraction(u, np.zeros(4), np.full(4, 2.0)), bool(seen))\n"
    "print('numba.np.arraymath' in sys.modules)\n"
    "import numba\n"
    "total = numba.njit(lambda a: np.cumsum(a))\n"
    "print(total(np.array([2.0, 0.5, 1.0])).tolist(), 'numba.np.arraymath' in sys.modules)\n"
)


def test_a_cached_kernel_loads_without_the_compiler_s_refresh_and_compiling_still_works() -> None:
    """Loading a cached kernel initialises numba's runtime only, not its compiler's registries
    (``_numba._LoadingCache``: with numba's refresh before each load, ``quadctl report`` took 2.51-3.20 s
    against 1.41-2.33 s without, alternating); a kernel
    compiled afterwards in the same process still gets them, from numba's compiler."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(ROOT)
    _run(ROOT)  # the package's own cache holds the kernel (compiled here if it did not)
    out = subprocess.run(
        [sys.executable, "-c", _LOAD_THEN_COMPILE], env=env, cwd=ROOT, capture_output=True, text=True, check=True
    )
    fraction, registries, compiled = out.stdout.strip().splitlines()
    # The first sample has a rotor beyond its limit (3.0 > fmax = 2.0), the second none: 1 / 2.
    assert fraction == "0.5 False"  # the right figure, loaded, not compiled
    assert registries == "False"  # numba.np.arraymath is one of the registries refresh() imports
    assert compiled == "[2.0, 2.5, 3.5] True"  # np.cumsum's lowering is in it: the compiler refreshed
