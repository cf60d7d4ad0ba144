"""Fast checks of the ament_python packaging: package.xml, setup.cfg, setup.py.

Also guards the design rules that the physics and HUMS cores import without rclpy
(only the thin node adapters, modules named ``*node``, may import it at the top), that the
benchmark harness (``rotor_bench``) stays out of the product packages and keeps its own
layers, and that the tracked tree names no tracker issue numbers.
"""
import configparser
import importlib
import importlib.metadata
import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import setuptools

ROOT = Path(__file__).resolve().parents[1]
PKG = 'sh60_rotor'
PYTHON_PACKAGES = ('rotor_sim', 'rotor_hums', 'rotor_bench')
#: the product: what the benchmark harness measures and what never imports it
PRODUCT_PACKAGES = ('rotor_sim', 'rotor_hums')
BENCH = 'rotor_bench'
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
    """Directories under rotor_sim/, rotor_hums/ and rotor_bench/ holding Python code."""
    for top in PYTHON_PACKAGES:
        for d in [ROOT / top, *(ROOT / top).rglob('*')]:
            if d.is_dir() and d.name != '__pycache__' and any(d.glob('*.py')):
                yield d


def _modules():
    """Dotted names of every module of rotor_sim, rotor_hums and rotor_bench, on disk."""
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


def test_data_files_install_every_shipped_file():
    """Every file of config/, msg/ and launch/ is installed under share/<pkg>/ (a new file
    missing from setup.py's data_files would be absent from colcon and pip installs)."""
    installed = {f for files in dict(SETUP['data_files']).values() for f in files}
    shipped = [f.relative_to(ROOT).as_posix() for d in ('config', 'msg', 'launch')
               for f in sorted((ROOT / d).glob('*')) if f.is_file() and f.name != 'README.md']
    assert any(f.startswith('config/') for f in shipped)
    assert any(f.startswith('msg/') for f in shipped)
    missing = sorted(set(shipped) - installed)
    assert not missing, f'not installed by setup.py data_files: {missing}'


def test_reference_bags_installed_under_share():
    """Every file of the reference dataset (bags/) lands in share/<pkg>/bags/<bag>/, where
    rotor_evaluate looks after `colcon build` (rotor_sim.install_paths)."""
    data_files = dict(SETUP['data_files'])
    shipped = sorted(f.relative_to(ROOT).as_posix() for f in (ROOT / 'bags').rglob('*')
                     if f.is_file())
    assert any(f.endswith('/metadata.yaml') for f in shipped)
    for f in shipped:
        dest = f'share/{PKG}/' + f.rsplit('/', 1)[0]
        assert f in data_files.get(dest, []), f'{f} not installed under {dest}'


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
        pytest.fail(f'{PKG} is not pip-installed in this environment: '
                    'run the tests with `make test`')
    installed = {ep.name: ep.value for ep in dist.entry_points if ep.group == 'console_scripts'}
    assert installed == CONSOLE_SCRIPTS, 'stale install: re-run `pip install -e .`'
    bindir = Path(sys.executable).parent
    for name in CONSOLE_SCRIPTS:
        assert (bindir / name).is_file(), f'{name} not installed in {bindir}'


# ---------------------------------------------------------------- the ROS wing rule
# ROS code lives under <package>/ros/; everything else is ROS-free: no rclpy, no message or
# service packages, at any import level. The console tools in cli/ reach ROS only through
# the package's own ros/ wing (imported inside main()). rosbags/mcap (pure-Python bag
# libraries) are allowed only in the bag modules and the wing.

ROS_MODULE_ROOTS = ('rclpy', 'rosidl_runtime_py', 'rosgraph_msgs', 'builtin_interfaces',
                    'rcl_interfaces', 'std_srvs', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
                    'diagnostic_msgs', 'domain_coordinator', 'launch', 'launch_ros')
BAG_MODULE_ROOTS = ('rosbags', 'mcap', 'mcap_ros2')
#: ROS-free modules that may use the bag libraries (bag files, feature logs, datasets)
BAG_MODULES = {'rotor_sim.bag_io', 'rotor_hums.records'}
#: ROS-free packages whose every module may use them (rotor_sim.bags: the bag modules by job)
BAG_PACKAGES = ('rotor_sim.bags.',)


def _imports(module: str):
    """(line, imported module root) of every import statement of ``module``, any level."""
    import ast
    path = ROOT.joinpath(*module.split('.'))
    path = path / '__init__.py' if path.is_dir() else path.with_suffix('.py')
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module or '', node.level


def test_ros_wing_rule_by_folder():
    """Outside <package>/ros/, no module imports ROS (checked statically, at any level)."""
    bad = []
    for m in _modules():
        if m.split('.')[1:2] == ['ros']:
            continue
        for line, name, level in _imports(m):
            root = name.split('.')[0]
            if level == 0 and (root in ROS_MODULE_ROOTS or root.endswith('_msgs')
                               or root.endswith('_srvs')):
                bad.append(f'{m}:{line} imports {name}')
            if level == 0 and root in BAG_MODULE_ROOTS and m not in BAG_MODULES \
                    and not m.startswith(BAG_PACKAGES):
                bad.append(f'{m}:{line} imports {name} (bag libraries: bag modules only)')
    assert not bad, 'ROS imports outside the ros/ wing:\n' + '\n'.join(bad)


def test_ros_wing_folders_exist_and_hold_the_nodes():
    for top in PYTHON_PACKAGES:
        assert (ROOT / top / 'ros' / '__init__.py').is_file(), f'{top}/ros/ missing'
    for script in ('rotor_sim_node', 'hums_node'):
        module = CONSOLE_SCRIPTS[script].partition(':')[0]
        assert module.split('.')[1] == 'ros', f'{script} is not in a ros/ wing: {module}'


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
    if any(m == "rclpy" or m.startswith("rclpy.") or m.endswith("_msgs") for m in sys.modules):
        report["imported_rclpy"] = name
        break
print(json.dumps(report))
'''


def test_cores_import_without_rclpy():
    modules = [m for m in _modules() if m.split('.')[1:2] != ['ros']]
    assert {'rotor_sim', 'rotor_hums', 'rotor_bench'} <= set(modules)
    proc = subprocess.run(
        [sys.executable, '-c', ROS_FREE_PROBE, json.dumps(modules)],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not report['errors'], '\n'.join(f'{k}:\n{v}' for k, v in report['errors'].items())
    assert report['imported_rclpy'] is None, (
        f"importing {report['imported_rclpy']} imports rclpy; only modules under ros/ may "
        "(CLI tools import the ros/ wing inside main())")


def test_nothing_reads_beside_the_checkout():
    """The checkout is self-contained: no product, test or tool file names a path beside
    it (the project's reference folder next to the checkout is for its developers, not a
    run-time input); the paper's stated results are read from the package's config."""
    from rotor_sim.baseline import config_dir
    from rotor_sim.reports import paper_comparison as pc
    assert pc.reference_path() == config_dir() / pc.REFERENCE_FILE
    outside = ("../shared", "shared/reference", "parents[2]", "parent.parent.parent")
    offenders = []
    for folder in (*PYTHON_PACKAGES, 'test', 'tools', 'launch'):
        for path in (ROOT / folder).rglob('*.py'):
            if path.name == Path(__file__).name:
                continue
            text = path.read_text(encoding='utf-8')
            offenders += [f"{path.relative_to(ROOT)}: {s}" for s in outside if s in text]
    assert not offenders, offenders


# ---------------------------------------------------------------- the benchmark harness

def _import_targets(module: str):
    """(line, absolute dotted name) of every module ``module`` imports, at any level:
    relative imports resolved against its package, and ``from X import y`` giving both
    ``X`` and ``X.y`` (``y`` may be a submodule)."""
    import ast
    path = ROOT.joinpath(*module.split('.'))
    is_pkg = path.is_dir()
    path = path / '__init__.py' if is_pkg else path.with_suffix('.py')
    package = module.split('.') if is_pkg else module.split('.')[:-1]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            base = (package[:len(package) - (node.level - 1)] if node.level else []) + (
                node.module.split('.') if node.module else [])
            yield node.lineno, '.'.join(base)
            for a in node.names:
                yield node.lineno, '.'.join(base + [a.name])


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + '.')


def test_nothing_in_the_product_imports_the_benchmark_harness():
    """rotor_bench depends on rotor_sim and rotor_hums, never the other way round (at any
    import level, relative imports included)."""
    bad = [f'{m}:{line} imports {target}'
           for m in _modules() if m.split('.')[0] in PRODUCT_PACKAGES
           for line, target in _import_targets(m) if _within(target, BENCH)]
    assert not bad, 'the product imports the benchmark harness:\n' + '\n'.join(bad)


def test_benchmark_harness_layers():
    """Inside rotor_bench: the ROS-free modules never import its ros/ wing or its CLI, the
    wing never imports the CLI (the CLI composes both)."""
    bad = []
    for m in _modules():
        if m.split('.')[0] != BENCH or m == f'{BENCH}.cli':
            continue
        in_wing = m.split('.')[1:2] == ['ros']
        for line, target in _import_targets(m):
            if _within(target, f'{BENCH}.cli'):
                bad.append(f'{m}:{line} imports the CLI {target}')
            if not in_wing and _within(target, f'{BENCH}.ros'):
                bad.append(f'{m}:{line} (ROS-free) imports the ROS wing {target}')
    assert not bad, 'rotor_bench layering:\n' + '\n'.join(bad)


def test_benchmark_console_script_is_the_harness_cli():
    assert CONSOLE_SCRIPTS['rotor_benchmark'] == f'{BENCH}.cli:main'


# ---------------------------------------------------------------- no tracker numbers

#: "issue" or "issues", an optional "#", then digits: the product speaks of itself
ISSUE_NUMBER = re.compile(r'\bissues?\s*#?\d+', re.IGNORECASE)
#: the one tracked file that may cite them
ISSUE_NUMBERS_ALLOWED = {'CHANGELOG.md'}


def _tracked_text_files():
    """(path, text) of every file git tracks here, binary files (a NUL byte, or not
    UTF-8) skipped."""
    try:
        out = subprocess.run(['git', '-C', str(ROOT), 'ls-files', '-z'], capture_output=True,
                             check=True, timeout=60).stdout
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f'not a git checkout ({exc})')
    for rel in filter(None, out.decode().split('\0')):
        path = ROOT / rel
        if not path.is_file():              # deleted in the work tree, not yet committed
            continue
        data = path.read_bytes()
        if b'\0' in data:
            continue
        try:
            yield rel, data.decode('utf-8')
        except UnicodeDecodeError:
            continue


def test_no_issue_numbers_in_the_tracked_tree():
    hits = [f'{rel}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}'
            for rel, text in _tracked_text_files() if rel not in ISSUE_NUMBERS_ALLOWED
            for m in ISSUE_NUMBER.finditer(text)]
    assert not hits, 'tracker issue numbers in the tree:\n' + '\n'.join(hits)
