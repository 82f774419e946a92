"""flatten/backends.py: the backends found through the "flatten.backends" entry points, each a
self-description (BackendSpec) whose parts load only when used."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flatten.backends import backend_config, backend_specs, make_workcell, simulated_backends
from flatten.errors import UsageError
from flatten.operators import CrumpleStyle

REPO = Path(__file__).resolve().parents[2]


def test_every_backend_describes_itself_and_its_config_checks():
    specs = backend_specs()
    assert list(specs) == ["pybullet", "real", "sapien", "synthetic"]
    assert simulated_backends() == ["pybullet", "sapien", "synthetic"]
    for name, spec in specs.items():
        assert spec.name == name and spec.summary and callable(spec.config) and callable(spec.workcell)
    assert [n for n, s in specs.items() if s.bench is not None] == ["pybullet", "sapien"]


def test_listing_backends_and_checking_a_config_start_no_engine():
    code = textwrap.dedent("""
        import sys
        from flatten.backends import backend_config, backend_specs
        backend_specs()
        for name in ("sapien", "pybullet", "real", "synthetic"):
            backend_config(name, {})
        print(sorted(m for m in ("sapien", "warp", "pybullet", "pyrealsense2", "franky", "pinocchio") if m in sys.modules))
    """)
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_a_bad_backend_name_or_key_is_one_line():
    with pytest.raises(UsageError, match="unknown backend 'nope'; choose one of: pybullet, real, sapien, synthetic"):
        backend_config("nope", {})
    with pytest.raises(UsageError, match="cloth_every"):
        backend_config("sapien", {"cloth_every": 0})
    with pytest.raises(UsageError, match="unknown key backend.colour"):
        backend_config("synthetic", {"colour": 1})


def test_a_backend_of_another_package_is_found_through_its_entry_point(tmp_path, monkeypatch):
    """An installed distribution that declares a "flatten.backends" entry point is a backend:
    nothing in flatten/ or backends/ changes. Here a distribution laid on sys.path by hand
    (its .dist-info is what pip would write), whose workcell is the synthetic one."""
    package = tmp_path / "lab_cell"
    package.mkdir()
    (package / "__init__.py").write_text(textwrap.dedent('''
        from flatten.backends import BackendSpec
        from flatten.errors import UsageError

        def config(values, cloth):
            if set(values) - {"size"}:
                raise UsageError(f"unknown key backend.{sorted(set(values) - {'size'})[0]}")
            return values

        def workcell(config, style):
            from backends.synthetic.workcell import SyntheticWorkcell
            return SyntheticWorkcell(size=config.get("size", 240))

        SPEC = BackendSpec(name="lab_cell", summary="a lab's own cell", simulated=False, config=config,
                           workcell=workcell)
    '''))
    info = tmp_path / "lab_cell-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lab-cell\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[flatten.backends]\nlab_cell = lab_cell:SPEC\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "lab_cell" in backend_specs() and "lab_cell" not in simulated_backends()
    with pytest.raises(UsageError, match="backend.colour"):
        backend_config("lab_cell", {"colour": 1})
    with make_workcell("lab_cell", backend_config("lab_cell", {"size": 120}), CrumpleStyle(name="none")) as cell:
        assert cell.camera.image_size() == (120, 120)
    monkeypatch.delitem(sys.modules, "lab_cell", raising=False)
