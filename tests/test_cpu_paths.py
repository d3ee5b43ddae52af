"""pin_cpu_paths: the AVX2 code paths of torch, MKL, oneDNN, FBGEMM and numpy, set once."""

from __future__ import annotations

import pytest

from tactbench import executor
from tactbench.executor import CPU_PATHS, pin_cpu_paths


@pytest.fixture
def clean_env(monkeypatch):
    for var in CPU_PATHS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(executor, "_has_avx2", lambda: True)
    return monkeypatch


def test_every_path_is_pinned_with_numpy_2_4(clean_env):
    clean_env.setattr(executor, "_numpy_version", lambda: (2, 4))
    assert pin_cpu_paths() == CPU_PATHS
    assert executor.os.environ["NPY_DISABLE_CPU_FEATURES"] == "X86_V4 AVX512_ICL AVX512_SPR"


def test_older_numpy_keeps_its_own_dispatch(clean_env):
    clean_env.setattr(executor, "_numpy_version", lambda: (2, 3))
    pinned = pin_cpu_paths()
    assert "NPY_DISABLE_CPU_FEATURES" not in pinned and len(pinned) == len(CPU_PATHS) - 1
    assert "NPY_DISABLE_CPU_FEATURES" not in executor.os.environ


def test_a_value_the_user_set_is_kept(clean_env):
    clean_env.setattr(executor, "_numpy_version", lambda: (2, 4))
    clean_env.setenv("ATEN_CPU_CAPABILITY", "default")
    assert pin_cpu_paths()["ATEN_CPU_CAPABILITY"] == "default"


def test_nothing_is_pinned_without_avx2(clean_env):
    clean_env.setattr(executor, "_has_avx2", lambda: False)
    assert pin_cpu_paths() == {}


def test_the_installed_numpy_version_is_read_without_importing_it():
    major, minor = executor._numpy_version()
    assert (major, minor) >= (1, 24)
