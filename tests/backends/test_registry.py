"""backends/registry.py: the backends as a table of self-descriptions (backends/spec.py)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import backends
from backends.registry import backend_specs, check_backend_config, make_workcell, simulated_backends
from flatten.errors import UsageError
from flatten.operators import CrumpleStyle

REPO = Path(__file__).resolve().parents[2]


def test_every_backend_package_describes_itself_and_its_parts_load():
    specs = backend_specs()
    assert list(specs) == ["pybullet", "real", "sapien"] and simulated_backends() == ["pybullet", "sapien"]
    for name, spec in specs.items():
        assert spec.name == name and spec.summary
        assert callable(spec.load("config").from_dict) and callable(spec.load("workcell"))
        assert (spec.bench is not None) == spec.simulated


def test_listing_backends_and_checking_a_config_start_no_engine():
    code = textwrap.dedent("""
        import sys
        from backends.registry import backend_specs, check_backend_config
        backend_specs()
        for name in ("sapien", "pybullet", "real"):
            check_backend_config(name, {})
        print(sorted(m for m in ("sapien", "warp", "pybullet", "pyrealsense2", "franky") if m in sys.modules))
    """)
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_a_bad_backend_name_or_key_is_one_line():
    with pytest.raises(UsageError, match="unknown backend 'nope'; choose one of: pybullet, real, sapien"):
        check_backend_config("nope", {})
    with pytest.raises(UsageError, match="cloth_every"):
        check_backend_config("sapien", {"cloth_every": 0})


def test_a_new_backend_package_is_found_without_touching_the_registry(tmp_path, monkeypatch):
    """A package dropped into backends/ with a SPEC is a backend (here the synthetic workcell)."""
    package = tmp_path / "synthetic_cell"
    package.mkdir()
    (package / "__init__.py").write_text(textwrap.dedent('''
        from backends.spec import BackendSpec
        SPEC = BackendSpec(name="synthetic_cell", summary="the tests' synthetic workcell", simulated=False,
                           config="backends.synthetic_cell.parts:Config", workcell="backends.synthetic_cell.parts:make")
    '''))
    (package / "parts.py").write_text(textwrap.dedent('''
        from flatten.errors import UsageError
        from flatten.record.testing import SyntheticWorkcell

        class Config:
            @classmethod
            def from_dict(cls, values, cloth=None):
                if set(values) - {"size"}:
                    raise UsageError(f"unknown key backend.{sorted(set(values) - {'size'})[0]}")
                return values

        def make(values, operator, cloth=None):
            return SyntheticWorkcell(size=values.get("size", 240))
    '''))
    monkeypatch.setattr(backends, "__path__", [*backends.__path__, str(tmp_path)])
    assert "synthetic_cell" in backend_specs()
    with pytest.raises(UsageError, match="backend.colour"):
        check_backend_config("synthetic_cell", {"colour": 1})
    with make_workcell("synthetic_cell", {"size": 120}, CrumpleStyle(name="none")) as cell:
        assert cell.camera.image_size() == (120, 120)
    monkeypatch.delitem(sys.modules, "backends.synthetic_cell", raising=False)
    monkeypatch.delitem(sys.modules, "backends.synthetic_cell.parts", raising=False)
