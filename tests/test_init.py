"""The package's public face (src/bullseye/__init__.py): every re-exported name resolves to
the object its stage module defines, while ``import bullseye`` itself loads no stage."""

import importlib
import subprocess
import sys

import pytest

import bullseye

#: Modules that take most of a cold start (numba alone about 0.6 s); the public face must
#: not load them until a name that needs them is used.
HEAVY = ("numba", "scipy", "matplotlib", "h5py", "astropy", "dask", "jax")


def loaded_after(code):
    """Top-level module names among ``HEAVY`` that a fresh interpreter holds after ``code``."""
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_import_bullseye_loads_no_heavy_module():
    assert loaded_after("import bullseye") == []


@pytest.mark.parametrize("name", sorted(bullseye._EXPORTS))
def test_every_public_name_is_its_module_object(name):
    module = importlib.import_module(bullseye._EXPORTS[name], "bullseye")
    assert getattr(bullseye, name) is getattr(module, name)
    namespace = {}
    exec(f"from bullseye import {name}", namespace)
    assert namespace[name] is getattr(module, name)


def test_dir_and_all_list_every_public_name():
    assert set(bullseye._EXPORTS) | {"BullseyeError", "__version__"} == set(bullseye.__all__)
    assert set(bullseye.__all__) <= set(dir(bullseye))
    assert len(bullseye.__all__) == len(set(bullseye.__all__))


def test_star_import_gives_every_public_name():
    namespace = {}
    exec("from bullseye import *", namespace)
    assert set(bullseye.__all__) <= set(namespace)


def test_stage_subpackages_are_attributes():
    assert bullseye.study is importlib.import_module("bullseye.study")
    assert bullseye.sim.__name__ == "bullseye.sim"


def test_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        bullseye.simulat  # noqa: B018
    with pytest.raises(ImportError):
        exec("from bullseye import simulat", {})
