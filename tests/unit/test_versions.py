"""Oldest supported numpy/scipy (stated in package.xml, checked on import) and the simulation's
integrator on a scipy whose LSODA is not re-entrant (Ubuntu 22.04 / Humble: scipy 1.8)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy
import pytest
import scipy

from jam_model import versions
from jam_model.errors import ModelError
from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim
from jam_model.pneumatics import board as board_module

REPO = Path(__file__).resolve().parents[2]


def test_the_installed_numpy_and_scipy_meet_the_stated_minimum():
    versions.check_versions()      # what import jam_model ran; this environment is CI's (requirements.txt)
    assert versions.version_tuple(numpy.__version__) >= versions.version_tuple(versions.MINIMUM["numpy"])
    assert versions.version_tuple(scipy.__version__) >= versions.version_tuple(versions.MINIMUM["scipy"])


def test_package_xml_states_the_same_minimum_versions():
    text = (REPO / "src/jam_model/package.xml").read_text()
    for name, minimum in versions.MINIMUM.items():
        assert re.search(rf'<exec_depend version_gte="{re.escape(minimum)}">python3-{name}</exec_depend>', text)


def test_an_older_numpy_or_scipy_is_refused_naming_the_version():
    with pytest.raises(ImportError, match=r"scipy >= 1\.8\.0.*found 1\.7\.3"):
        versions.check_versions({"numpy": "1.26.4", "scipy": "1.7.3"})
    with pytest.raises(ImportError, match=r"numpy >= 1\.21\.5.*found 1\.19\.5"):
        versions.check_versions({"numpy": "1.19.5", "scipy": "1.8.0"})
    versions.check_versions({"numpy": "1.21.5", "scipy": "1.8.0rc1"})


@pytest.mark.parametrize("version, method", [("1.8.0", "implicit"), ("1.11.4", "implicit"), ("1.16.2", "implicit"),
                                             ("1.17.0", "LSODA"), ("1.17.1", "LSODA"), ("2.0.0", "LSODA")])
def test_the_default_integrator_is_lsoda_only_where_it_is_re_entrant(version, method):
    assert versions.default_method(version) == method


def _config():
    return PneumaticConfig(chambers=(ChamberSpec("seg0"),), fibers=(FiberSpec("seg0/f0"),), noise_std=0.0)


def test_on_an_old_scipy_the_default_boards_share_a_process_and_a_second_lsoda_is_refused(monkeypatch):
    monkeypatch.setattr(board_module, "lsoda_is_reentrant", lambda: False)
    monkeypatch.setattr(board_module, "default_method", lambda: "implicit")
    import weakref

    # The boards other tests left alive in this process are not this test's: a fresh registry.
    monkeypatch.setattr(board_module, "_LIVE", weakref.WeakSet())
    first, second = PneumaticSim(_config()), PneumaticSim(_config())     # the default: "auto"
    assert first.method == second.method == "implicit"
    for sim in (first, second):
        sim.advance(0.05)
    lsoda = PneumaticSim(_config(), method="LSODA")                    # one LSODA board is fine
    lsoda.advance(0.05)
    with pytest.raises(ModelError, match=r"LSODA is not re-entrant.*scipy >= 1\.17\.0"):
        PneumaticSim(_config(), method="LSODA")


def test_on_this_scipy_two_default_boards_advance_in_one_process():
    first, second = PneumaticSim(_config()), PneumaticSim(_config())
    assert first.method == versions.default_method()
    for _ in range(3):
        first.advance(0.02)
        second.advance(0.02)
    assert first.time == pytest.approx(second.time) == pytest.approx(0.06)


# third-party module imported by jam_controller -> its rosdep key in package.xml
_ROSDEP_KEYS = {"serial": "python3-serial", "pymodbus": "python3-pymodbus", "yaml": "python3-yaml",
                "numpy": "python3-numpy", "scipy": "python3-scipy", "matplotlib": "python3-matplotlib",
                "lifecycle_msgs": "lifecycle_msgs"}


def test_every_third_party_module_jam_controller_imports_has_its_rosdep_key():
    import ast

    package = REPO / "src/jam_controller"
    imported = set()
    for path in (package / "jam_controller").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    xml = (package / "package.xml").read_text()
    missing = sorted(key for module, key in _ROSDEP_KEYS.items()
                     if module in imported and f"<exec_depend>{key}</exec_depend>" not in xml
                     and f">{key}</exec_depend>" not in xml)
    assert "serial" in imported and "pymodbus" in imported      # the check sees the boards' imports
    assert missing == []
