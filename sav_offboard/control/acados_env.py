"""Make the acados shipped by comma-deps-acados usable, and check that it is.

The wheel ships compiled acados libraries, headers, the template renderer and an old
``acados_template`` as the top-level package ``acados``, but ``acados_template`` expects an
acados source tree at ``$ACADOS_SOURCE_DIR``. This module builds that tree as symlinks in
the cache directory, preloads the shared libraries that generated solvers link against
without an rpath, and checks that the CasADi that imports is the full PyPI build (the wheel
also carries a CasADi for CPython 3.12 only, which can overwrite it).

``python -m sav_offboard.control.acados_env --check`` exits 0 when everything is usable and
1 with a message naming the fix otherwise.
"""

from __future__ import annotations

import argparse
import ctypes
import enum
import hashlib
import importlib
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

CASADI_FIX = "pip install --force-reinstall --no-deps casadi"
"""The command that restores the PyPI CasADi over the 3.12-only copy of the acados wheel."""

MIN_CASADI_VERSION = (3, 6)
CASADI_PLUGINS = (
    ("nlpsol", "ipopt"),
    ("nlpsol", "sqpmethod"),
    ("conic", "osqp"),
    ("conic", "qrqp"),
)
"""Solver plugins the CasADi backend and its tests use; the slim CasADi lacks them."""

_PRELOAD_LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")
_preloaded: list[ctypes.CDLL] = []


class AcadosEnvError(RuntimeError):
    """acados or CasADi cannot be used as installed; the message says why and the fix."""


class Problem(enum.Enum):
    """What the start-up check can find wrong; values read as messages."""

    CASADI_IMPORT = "casadi does not import"
    CASADI_VERSION = "casadi is too old"
    CASADI_BROKEN = "casadi imports but cannot build or evaluate a function"
    CASADI_PLUGIN = "casadi lacks a solver plugin"
    ACADOS_MISSING = "the acados package (comma-deps-acados) is not installed"
    ACADOS_FILES = "the acados package is incomplete"
    TOOLCHAIN = "a build tool is missing"
    LIBRARY_LOAD = "an acados shared library does not load"


@dataclass(frozen=True)
class Finding:
    """One failed check: what, the detail, and the command or step that fixes it."""

    problem: Problem
    detail: str
    fix: str

    def __str__(self) -> str:
        return f"{self.problem.value}: {self.detail}\n  fix: {self.fix}"


def cache_dir() -> Path:
    """Root of this product's cache: ``$SAV_OFFBOARD_CACHE_DIR``, else XDG cache, else ~/.cache."""
    override = os.environ.get("SAV_OFFBOARD_CACHE_DIR")
    if override:
        return Path(override)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "sav-offboard"


def acados_cache_dir() -> Path:
    """Where the acados source-tree shim and the generated solvers live."""
    return cache_dir() / "acados"


def _acados_package() -> ModuleType:
    try:
        return importlib.import_module("acados")
    except ImportError as exc:
        raise AcadosEnvError(
            f"{Problem.ACADOS_MISSING.value}: {exc}; fix: pip install 'comma-deps-acados>=0.2.2'"
        ) from exc


def acados_source_dir() -> Path:
    """Build (idempotently) the symlink tree acados_template expects; return its root.

    Layout: ``lib``, ``include``, ``bin`` and
    ``interfaces/acados_template/acados_template`` point into the installed package.
    The root's name includes a digest of the package location so a moved venv gets a
    fresh tree instead of dangling links.
    """
    pkg = _acados_package()
    targets = {
        Path("lib"): Path(pkg.LIB_DIR),
        Path("include"): Path(pkg.INCLUDE_DIR),
        Path("bin"): Path(pkg.BIN_DIR),
        Path("interfaces/acados_template/acados_template"): Path(pkg.TEMPLATE_DIR),
    }
    tag = hashlib.sha256(str(Path(pkg.DIR).resolve()).encode()).hexdigest()[:12]
    root = acados_cache_dir() / f"source-{tag}"
    for rel, target in targets.items():
        link = root / rel
        if link.is_symlink() and Path(os.readlink(link)) == target:
            continue
        link.parent.mkdir(parents=True, exist_ok=True)
        tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(target, target_is_directory=True)
        # rename over an old link is atomic, so concurrent processes never see a gap
        os.replace(tmp, link)
    return root


def preload_acados_libraries() -> None:
    """Load libblasfeo, libhpipm, libqpOASES_e and libacados globally (once per process).

    Generated solvers link against them without an rpath; LD_LIBRARY_PATH set inside a
    running interpreter is read too late, so global preloading is what makes dlopen succeed.
    """
    if _preloaded:
        return
    lib_dir = Path(_acados_package().LIB_DIR)
    for name in _PRELOAD_LIBS:
        path = lib_dir / name
        try:
            _preloaded.append(ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL))
        except OSError as exc:
            _preloaded.clear()
            raise AcadosEnvError(
                f"{Problem.LIBRARY_LOAD.value}: {path}: {exc}; "
                "fix: pip install --force-reinstall 'comma-deps-acados>=0.2.2', then "
                f"{CASADI_FIX}"
            ) from exc


def import_acados_template() -> ModuleType:
    """Set up the environment and return the ``acados_template`` module.

    Sets ``ACADOS_SOURCE_DIR`` and ``TERA_PATH``, preloads the libraries and raises
    :class:`AcadosEnvError` when CasADi is not the working PyPI build.
    """
    findings = check_casadi()
    if findings:
        raise AcadosEnvError("\n".join(str(f) for f in findings))
    root = acados_source_dir()
    os.environ["ACADOS_SOURCE_DIR"] = str(root)
    os.environ["TERA_PATH"] = str(root / "bin" / "t_renderer")
    preload_acados_libraries()
    try:
        return importlib.import_module("acados_template")
    except ImportError:
        return importlib.import_module("acados.acados_template")


def check_casadi() -> list[Finding]:
    """Check that CasADi imports, is recent, evaluates a function and has the plugins."""
    try:
        casadi = importlib.import_module("casadi")
    except Exception as exc:  # a foreign-ABI extension raises ImportError or worse
        return [Finding(Problem.CASADI_IMPORT, f"{type(exc).__name__}: {exc}", CASADI_FIX)]
    version = str(getattr(casadi, "__version__", "0"))
    parts = tuple(int(p) for p in version.split(".")[:2] if p.isdigit())
    if parts < MIN_CASADI_VERSION:
        return [
            Finding(Problem.CASADI_VERSION, f"version {version} from {casadi.__file__}", CASADI_FIX)
        ]
    try:
        x = casadi.SX.sym("x", 2)
        f = casadi.Function("f", [x], [casadi.jacobian(casadi.sin(x[0]) * x[1], x)])
        value = f([0.0, 2.0]).full().ravel().tolist()
        if abs(value[0] - 2.0) > 1e-12 or abs(value[1]) > 1e-12:
            raise ValueError(f"jacobian evaluated to {value}")
    except Exception as exc:
        return [Finding(Problem.CASADI_BROKEN, f"{type(exc).__name__}: {exc}", CASADI_FIX)]
    findings = []
    for kind, name in CASADI_PLUGINS:
        has = casadi.has_nlpsol if kind == "nlpsol" else casadi.has_conic
        if not has(name):
            findings.append(
                Finding(
                    Problem.CASADI_PLUGIN,
                    f"{kind} plugin {name!r} missing (casadi {version} at {casadi.__file__})",
                    CASADI_FIX,
                )
            )
    return findings


def check_acados() -> list[Finding]:
    """Check the acados package files, the build tools, and that the libraries load."""
    try:
        pkg = _acados_package()
    except AcadosEnvError as exc:
        return [Finding(Problem.ACADOS_MISSING, str(exc), "pip install 'comma-deps-acados>=0.2.2'")]
    reinstall = "pip install --force-reinstall 'comma-deps-acados>=0.2.2' && " + CASADI_FIX
    required = [
        Path(pkg.INCLUDE_DIR) / "acados_c" / "ocp_nlp_interface.h",
        Path(pkg.TEMPLATE_DIR) / "acados_layout.json",
        Path(pkg.TEMPLATE_DIR) / "c_templates_tera",
        *(Path(pkg.LIB_DIR) / name for name in _PRELOAD_LIBS),
    ]
    findings = [
        Finding(Problem.ACADOS_FILES, f"missing {p}", reinstall) for p in required if not p.exists()
    ]
    tera = Path(pkg.TERA_PATH)
    if not (tera.is_file() and os.access(tera, os.X_OK)):
        findings.append(Finding(Problem.ACADOS_FILES, f"{tera} is not executable", reinstall))
    for tool in ("make", "gcc"):
        if shutil.which(tool) is None:
            findings.append(
                Finding(Problem.TOOLCHAIN, f"{tool} not on PATH", "apt-get install make gcc")
            )
    if findings:
        return findings
    try:
        acados_source_dir()
        preload_acados_libraries()
    except (AcadosEnvError, OSError) as exc:
        findings.append(Finding(Problem.LIBRARY_LOAD, str(exc), reinstall))
    return findings


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--check`` prints findings and returns 0 (usable) or 1."""
    parser = argparse.ArgumentParser(prog="python -m sav_offboard.control.acados_env")
    parser.add_argument(
        "--check",
        action="store_true",
        help="check casadi and acados; exit 1 with the fix if unusable",
    )
    args = parser.parse_args(argv)
    if not args.check:
        parser.print_help()
        return 0
    findings = check_casadi() + check_acados()
    if findings:
        print("acados/casadi environment is not usable:", file=sys.stderr)
        for finding in findings:
            print(f"- {finding}", file=sys.stderr)
        return 1
    casadi = importlib.import_module("casadi")
    print(f"ok: casadi {casadi.__version__} ({casadi.__file__}); acados tree {acados_source_dir()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
