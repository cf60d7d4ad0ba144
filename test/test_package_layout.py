"""Fast checks of the ament_python packaging: package.xml, setup.cfg, setup.py.

Also guards the design rule that the physics and HUMS cores import without rclpy
(only the thin node adapters, modules named ``*node``, may import it at the top).
"""
import configparser
import fnmatch
import importlib
import importlib.metadata
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import setuptools

ROOT = Path(__file__).resolve().parents[1]
PKG = 'sh60_rotor'
PYTHON_PACKAGES = ('rotor_sim', 'rotor_hums')
REQUIRED_EXEC_DEPENDS = {
    'rclpy', 'geometry_msgs', 'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
    'std_msgs', 'python3-numpy', 'python3-scipy', 'python3-matplotlib',
}


def _read_setup_kwargs():
    """Run setup.py with setuptools.setup intercepted; return its keyword arguments."""
    captured = {}
    real_setup = setuptools.setup
    setuptools.setup = lambda **kw: captured.update(kw)
    try:
        code = compile((ROOT / 'setup.py').read_text(), 'setup.py', 'exec')
        cwd = os.getcwd()
        os.chdir(ROOT)  # setup.py globs relative paths
        try:
            exec(code, {'__name__': '__main__', '__file__': str(ROOT / 'setup.py')})
        finally:
            os.chdir(cwd)
    finally:
        setuptools.setup = real_setup
    assert captured, 'setup.py did not call setuptools.setup()'
    return captured


SETUP = _read_setup_kwargs()
CONSOLE_SCRIPTS = {
    name.strip(): target.strip()
    for name, target in (s.split('=', 1) for s in SETUP['entry_points']['console_scripts'])
}


def _package_dirs():
    """Directories under rotor_sim/ and rotor_hums/ holding Python code."""
    for top in PYTHON_PACKAGES:
        for d in [ROOT / top, *(ROOT / top).rglob('*')]:
            if d.is_dir() and d.name != '__pycache__' and any(d.glob('*.py')):
                yield d


def _modules():
    """Dotted names of every module of rotor_sim and rotor_hums, found on disk."""
    mods = []
    for d in _package_dirs():
        pkg = '.'.join(d.relative_to(ROOT).parts)
        for f in sorted(d.glob('*.py')):
            mods.append(pkg if f.stem == '__init__' else f'{pkg}.{f.stem}')
    return sorted(mods)


# ---------------------------------------------------------------- package.xml

def test_package_xml():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PKG
    assert root.findtext('version') == SETUP['version']
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_python'
    exec_depends = {e.text for e in root.findall('exec_depend')}
    exec_depends |= {e.text for e in root.findall('depend')}
    assert REQUIRED_EXEC_DEPENDS <= exec_depends, REQUIRED_EXEC_DEPENDS - exec_depends
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}


# ---------------------------------------------------------------- setup.cfg / setup.py

def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(ROOT / 'setup.cfg')
    assert cfg.get('develop', 'script_dir') == f'$base/lib/{PKG}'
    assert cfg.get('install', 'install_scripts') == f'$base/lib/{PKG}'


def test_setup_py_ament_data_files():
    assert SETUP['name'] == PKG
    data_files = dict(SETUP['data_files'])
    assert data_files['share/ament_index/resource_index/packages'] == [f'resource/{PKG}']
    assert data_files[f'share/{PKG}'] == ['package.xml']
    for files in data_files.values():
        for f in files:
            assert (ROOT / f).is_file(), f'data_files names a missing file: {f}'


def test_every_python_package_is_listed_in_setup_py():
    """setup.py lists packages explicitly: a new subpackage must be added there."""
    on_disk = set()
    for d in _package_dirs():
        rel = d.relative_to(ROOT)
        assert (d / '__init__.py').is_file(), f'{rel}/ has .py files but no __init__.py'
        on_disk.add('.'.join(rel.parts))
    listed = set(SETUP['packages'])
    assert on_disk == listed, (f'missing from setup.py packages: {sorted(on_disk - listed)}; '
                               f'listed but absent: {sorted(listed - on_disk)}')


def test_package_data_covers_data_files():
    data = ROOT / 'rotor_sim' / 'data'
    patterns = SETUP.get('package_data', {}).get('rotor_sim', [])
    for f in (data.iterdir() if data.is_dir() else []):
        if f.suffix in ('.csv', '.yaml'):
            rel = f.relative_to(ROOT / 'rotor_sim').as_posix()
            assert any(fnmatch.fnmatch(rel, p) for p in patterns), f'{rel} would not ship'


@pytest.mark.parametrize('script', sorted(CONSOLE_SCRIPTS))
def test_console_script_target_imports_and_is_callable(script):
    module_name, _, attr = CONSOLE_SCRIPTS[script].partition(':')
    module = importlib.import_module(module_name.strip())
    assert callable(getattr(module, attr.strip() or 'main', None)), CONSOLE_SCRIPTS[script]


def test_installed_console_scripts_match_setup_py():
    """The pip (editable) install in this interpreter's env is not stale."""
    try:
        dist = importlib.metadata.distribution(PKG)
    except importlib.metadata.PackageNotFoundError:
        pytest.fail(f'{PKG} is not pip-installed in this environment: run the tests with `make test`')
    installed = {ep.name: ep.value for ep in dist.entry_points if ep.group == 'console_scripts'}
    assert installed == CONSOLE_SCRIPTS, 'stale install: re-run `pip install -e .`'
    bindir = Path(sys.executable).parent
    for name in CONSOLE_SCRIPTS:
        assert (bindir / name).is_file(), f'{name} not installed in {bindir}'


# ---------------------------------------------------------------- ROS-free cores

ROS_FREE_PROBE = r'''
import importlib, json, sys, traceback
report = {"imported_rclpy": None, "errors": {}}
for name in json.loads(sys.argv[1]):
    try:
        importlib.import_module(name)
    except Exception:
        report["errors"][name] = traceback.format_exc(limit=-3)
        continue
    if "rclpy" in sys.modules:
        report["imported_rclpy"] = name
        break
print(json.dumps(report))
'''


def test_cores_import_without_rclpy():
    modules = [m for m in _modules() if not m.rsplit('.', 1)[-1].endswith('node')]
    assert 'rotor_sim' in modules and 'rotor_hums' in modules
    proc = subprocess.run(
        [sys.executable, '-c', ROS_FREE_PROBE, json.dumps(modules)],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not report['errors'], '\n'.join(f'{k}:\n{v}' for k, v in report['errors'].items())
    assert report['imported_rclpy'] is None, (
        f"importing {report['imported_rclpy']} imports rclpy; only *node modules may "
        "(CLI tools import rclpy inside main())")
