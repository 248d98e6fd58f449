"""Shared test setup: headless rendering and one thread, before anything imports mujoco/torch."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

TOOLS = Path(__file__).resolve().parents[1] / "tools"


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Every test on one torch thread, restored after it: an agent built with `threads=N` sets
    torch's global count, which would otherwise leak into the tests after it on that worker."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def load_tool(monkeypatch) -> Callable[[str], ModuleType]:
    """A script of tools/ as a module (tools/ is not a package), registered in sys.modules for
    the test's duration as a script run is (dataclasses look their module up there)."""

    def load(name: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        monkeypatch.setitem(sys.modules, name, module)
        spec.loader.exec_module(module)
        return module

    return load
