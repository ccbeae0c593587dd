"""The start-up check of the acados/CasADi environment (``acados_env --check``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sav_offboard.control import acados_env

REPO = Path(__file__).resolve().parents[2]


def _check(env_extra: dict[str, str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, **env_extra}
    pythonpath = [p for p in (env_extra.get("PYTHONPATH"), str(REPO)) if p]
    env["PYTHONPATH"] = os.pathsep.join(pythonpath)
    return subprocess.run([sys.executable, "-m", "sav_offboard.control.acados_env", "--check"],
                          capture_output=True, text=True, env=env, timeout=120, check=False)


def test_check_passes_in_this_environment(tmp_path: Path) -> None:
    res = _check({"SAV_OFFBOARD_CACHE_DIR": str(tmp_path)})
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ok: casadi")
    assert acados_env.check_casadi() == []


def test_check_fails_with_the_fix_when_casadi_is_the_foreign_build(tmp_path: Path) -> None:
    # A casadi that cannot import on this interpreter, as the wheel's CPython 3.12 copy does;
    # it shadows the real one for the child process only.
    fake = tmp_path / "shadow" / "casadi"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(
        "raise ImportError(\"No module named 'casadi._casadi' (built for cpython-312)\")\n")
    res = _check({"PYTHONPATH": str(tmp_path / "shadow"),
                  "SAV_OFFBOARD_CACHE_DIR": str(tmp_path / "cache")})
    assert res.returncode == 1
    assert "casadi does not import" in res.stderr
    assert acados_env.CASADI_FIX in res.stderr


def test_check_reports_a_casadi_without_solver_plugins(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The slim casadi of the wheel has the symbolic core but none of the solver plugins;
    # the real module is told it has none for the duration of this test.
    import casadi

    monkeypatch.setattr(casadi, "has_nlpsol", lambda name: name == "sqpmethod")
    monkeypatch.setattr(casadi, "has_conic", lambda name: False)
    findings = acados_env.check_casadi()
    assert {f.problem for f in findings} == {acados_env.Problem.CASADI_PLUGIN}
    assert sorted(f.detail.split("'")[1] for f in findings) == ["ipopt", "osqp", "qrqp"]
    assert all(f.fix == acados_env.CASADI_FIX for f in findings)


def test_source_tree_shim_has_what_acados_template_reads(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SAV_OFFBOARD_CACHE_DIR", str(tmp_path))
    root = acados_env.acados_source_dir()
    assert root.is_relative_to(tmp_path / "acados")
    layout = root / "interfaces/acados_template/acados_template/acados_layout.json"
    assert layout.is_file()
    assert (root / "lib" / "libacados.so").is_file()
    assert (root / "include" / "acados_c" / "ocp_nlp_interface.h").is_file()
    tera = root / "bin" / "t_renderer"
    assert tera.is_file() and os.access(tera, os.X_OK)
    # idempotent, and a stale link is replaced
    assert acados_env.acados_source_dir() == root
    (root / "bin").unlink()
    (root / "bin").symlink_to(tmp_path, target_is_directory=True)
    acados_env.acados_source_dir()
    assert (root / "bin" / "t_renderer").is_file()


def test_missing_build_tools_are_reported(monkeypatch: pytest.MonkeyPatch,
                                          tmp_path: Path) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no make, no gcc
    findings = acados_env.check_acados()
    assert {f.problem for f in findings} == {acados_env.Problem.TOOLCHAIN}
    assert sorted(f.detail for f in findings) == ["gcc not on PATH", "make not on PATH"]


def test_cache_dir_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("SAV_OFFBOARD_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert acados_env.acados_cache_dir() == tmp_path / "sav-offboard" / "acados"
    assert not acados_env.acados_cache_dir().is_relative_to(REPO)
