"""The launch files, checked without ``launch`` (not installable here; PLATFORM-NOTES).

* ``launch/sim_and_hums.launch.py`` compiles; parsed as an AST, its ``Node`` actions start
  console scripts of setup.py with the node names of :mod:`rotor_sim.wire`, it declares
  every argument of ``ARGUMENTS`` and never puts a ``LaunchConfiguration`` in a list (the
  flattening pitfall); its launch-free helpers give, for every fault kind, sensor profile
  and time setting, parameters that the nodes declare and that the sim's schema accepts
  (with the conversions the node applies to start-up values), and ``faults`` is a list
  of strings.
* ``launch/sim_and_hums.launch.xml`` parses; a small evaluator of the substitutions it
  uses (``$(var)``, ``$(eval)``, ``$(find-pkg-share)``, ``<let>``, ``if``, ``ros_args``
  ``-p`` pairs, ``<param from>``) resolves it per scenario: exactly one sim and one HUMS
  node, existing executables, declared parameters, valid values -- and the same
  parameters as the Python file.
* Both files declare the same arguments with the same defaults, and setup.py installs
  them under ``share/sh60_rotor/launch``.
"""
from __future__ import annotations

import ast
import importlib.util
import re
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from rotor_hums.ros.hums_node import PARAMETERS as HUMS_PARAMETERS
from rotor_sim import sim_params, wire
from rotor_sim.faults import FAULT_KINDS

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_DIR = ROOT / "launch"
PY_FILE = LAUNCH_DIR / "sim_and_hums.launch.py"
XML_FILE = LAUNCH_DIR / "sim_and_hums.launch.xml"
RCLPY_BUILTINS = {"use_sim_time", "start_type_description_service"}


def setup_kwargs() -> dict:
    import setuptools
    captured = {}
    real = setuptools.setup
    setuptools.setup = lambda **kw: captured.update(kw)
    try:
        src = (ROOT / "setup.py").read_text()
        import os
        cwd = os.getcwd()
        os.chdir(ROOT)
        try:
            exec(compile(src, "setup.py", "exec"), {"__name__": "__main__"})
        finally:
            os.chdir(cwd)
    finally:
        setuptools.setup = real
    return captured


SETUP = setup_kwargs()
CONSOLE_SCRIPTS = {s.split("=")[0].strip() for s in SETUP["entry_points"]["console_scripts"]}
SIM_SPECS = {s.name: s for s in sim_params.all_parameter_specs()}


def load_py_launch():
    spec = importlib.util.spec_from_file_location("sim_and_hums_launch", PY_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)          # must not need `launch` (imports are lazy)
    return mod


LP = load_py_launch()
DEFAULTS = {name: default for name, default, _ in LP.ARGUMENTS}


def sim_config(params: dict):
    """What the sim does with start-up values: the node's conversions
    (``coerce_parameter`` when present), then the strict schema check."""
    coerce = getattr(sim_params, "coerce_parameter", None)
    values = {}
    for k, v in params.items():
        assert k in SIM_SPECS or k in RCLPY_BUILTINS, f"rotor_sim_node declares no {k!r}"
        values[k] = coerce(SIM_SPECS[k], v) if coerce is not None and k in SIM_SPECS else v
    return sim_params.validate_parameters(values)


# ------------------------------------------------------------------------ scenarios
def scenarios():
    out = [("defaults", {})]
    for kind in FAULT_KINDS:
        out.append((f"{kind}-blade2", {"fault": kind, "fault_blade": "2"}))
    out += [
        ("track_split-blade3-mag", {"fault": "track_split", "fault_blade": "3",
                                    "fault_magnitude": "1.0"}),
        ("friction-mag150", {"fault": "friction_lag_hinge", "fault_blade": "4",
                             "fault_magnitude": "150"}),
        ("noisy", {"sensors": "noisy_sensors"}),
        ("dataset-torsion", {"sensors": "dataset_sensors", "fault": "torsion_crack",
                             "fault_magnitude": "0.5"}),
        ("rtf4", {"real_time_factor": "4.0"}),
        ("sim-time-rtf1", {"use_sim_time": "true"}),
        ("namespace", {"namespace": "bench"}),
        ("fault-learned-baseline", {"fault": "bending_crack", "hums_baseline": "learn"}),
        ("model-baseline", {"hums_baseline": "model"}),
        ("mission", {"mission": "cruise_check", "fault": "torsion_crack"}),
    ]
    return out


SCENARIOS = scenarios()
IDS = [s[0] for s in SCENARIOS]


def expected_faults(args):
    kind = args.get("fault", DEFAULTS["fault"])
    return [] if kind in ("", "none") else [kind]


# ------------------------------------------------------------------------ Python file
def test_python_launch_file_compiles_and_needs_no_launch_at_import():
    src = PY_FILE.read_text()
    tree = ast.parse(src, str(PY_FILE))
    compile(tree, str(PY_FILE), "exec")
    top_imports = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    for n in top_imports:
        mods = [a.name for a in n.names] if isinstance(n, ast.Import) else [n.module or ""]
        assert not any(m.split(".")[0] in ("launch", "launch_ros", "ament_index_python")
                       for m in mods), f"top-level import of {mods}: keep launch imports lazy"
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in names


def _const(tree, name):
    for n in tree.body:
        if isinstance(n, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name
                                             for t in n.targets):
            return ast.literal_eval(n.value)
    raise KeyError(name)


def test_python_launch_nodes_name_console_scripts_and_wire_names():
    tree = ast.parse(PY_FILE.read_text())
    # the package's own nodes (the optional diagnostic_aggregator node is checked apart)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", getattr(n.func, "attr", None)) == "Node"
             and any(k.arg == "package" and getattr(k.value, "id", "") == "PACKAGE"
                     for k in n.keywords)]
    assert len(calls) == 2
    seen = {}
    for c in calls:
        kw = {k.arg: k.value for k in c.keywords}
        for key in ("package", "executable", "name", "parameters"):
            assert key in kw, f"Node(...) without {key}="
        resolve = (lambda v: _const(tree, v.id) if isinstance(v, ast.Name)
                   else ast.literal_eval(v))
        exe, name = resolve(kw["executable"]), resolve(kw["name"])
        assert resolve(kw["package"]) == wire.PACKAGE
        assert exe in CONSOLE_SCRIPTS, f"{exe} is not a console script of setup.py"
        seen[exe] = name
    assert seen == {"rotor_sim_node": wire.SIM_NODE, "hums_node": wire.HUMS_NODE}


def test_python_launch_has_no_substitution_inside_a_list():
    """``[LaunchConfiguration(...)]`` is flattened to one STRING by launch_ros."""
    tree = ast.parse(PY_FILE.read_text())
    for lst in (n for n in ast.walk(tree) if isinstance(n, (ast.List, ast.Tuple))):
        for e in lst.elts:
            if isinstance(e, ast.Call):
                fn = getattr(e.func, "id", getattr(e.func, "attr", ""))
                assert fn not in ("LaunchConfiguration", "PythonExpression",
                                  "TextSubstitution"), \
                    f"line {e.lineno}: a substitution inside a list literal"


def test_python_launch_declares_every_argument():
    tree = ast.parse(PY_FILE.read_text())
    decl = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, "id", None) == "DeclareLaunchArgument"]
    assert decl, "no DeclareLaunchArgument"
    args = LP.ARGUMENTS
    names = [a[0] for a in args]
    assert names == ["fault", "fault_blade", "fault_magnitude", "sensors",
                     "real_time_factor", "use_sim_time", "namespace", "hums_baseline",
                     "mission", "aggregator"]
    assert all(isinstance(d, str) and desc for _, d, desc in args)


@pytest.mark.parametrize("label,over", SCENARIOS, ids=IDS)
def test_python_launch_parameters_are_declared_and_valid(label, over):
    args = {**DEFAULTS, **over}
    sim = LP.sim_parameters(args, str(ROOT))
    hums = LP.hums_parameters(args)
    # faults reaches launch_ros as a real list of strings (no flattening)
    assert isinstance(sim["faults"], list) and all(isinstance(f, str) for f in sim["faults"])
    # the no-fault entry must not be an empty list (launch_ros cannot pass one)
    assert all(not (isinstance(v, list) and not v) for v in sim.values())
    cfg = sim_config(sim)
    assert [f.kind for f in cfg.faults] == expected_faults(args)
    for k in hums:
        assert k in HUMS_PARAMETERS or k in RCLPY_BUILTINS, f"hums_node declares no {k!r}"
    sim_time = args["use_sim_time"] == "true" or float(args["real_time_factor"]) != 1.0
    assert hums["use_sim_time"] is sim_time and cfg.publish_clock is sim_time
    # an injected fault is judged against the model; a healthy start learns, checked
    assert hums["baseline"] == (args["hums_baseline"] if args["hums_baseline"] != "auto"
                                else ("model" if expected_faults(args) else "model+learn"))
    assert cfg.real_time_factor == float(args["real_time_factor"])
    if over.get("fault") and over.get("fault_blade"):
        b = int(over["fault_blade"])
        want = tuple(sorted({b, (b + 1) % 4 + 1})) if over["fault"] == "track_split" else (b,)
        assert cfg.faults[0].blades == want
    if over.get("fault_magnitude"):
        assert cfg.faults[0].magnitude == float(over["fault_magnitude"])
    if over.get("sensors") == "noisy_sensors":
        assert cfg.realism.noise["tip_flap"] > 0
    assert (cfg.mission.name if cfg.mission else "") == args["mission"]


@pytest.mark.parametrize("bad", [{"fault_blade": "5", "fault": "torsion_crack"},
                                 {"fault_blade": "x", "fault": "torsion_crack"},
                                 {"sensors": "loud"}, {"real_time_factor": "fast"},
                                 {"use_sim_time": "maybe"}])
def test_python_launch_refuses_bad_arguments_with_the_argument_name(bad):
    args = {**DEFAULTS, **bad}
    with pytest.raises(ValueError) as e:
        LP.sim_parameters(args, str(ROOT))
        LP.hums_parameters(args)
    assert next(iter(k for k in bad if k != "fault")) in str(e.value)


# ------------------------------------------------------------------------ XML file
_SUB = re.compile(r"""\$\((?P<name>[a-z][a-z-]*)"""
                  r"""(?P<args>(?:\s+(?:"[^"$]*"|'[^'$]*'|[^\s()$"']+))*)\s*\)""")


def _resolve(text: str, variables: dict) -> str:
    """Innermost-first evaluation of the substitutions the XML file uses."""
    text = text or ""
    for _ in range(100):
        m = _SUB.search(text)
        if m is None:
            assert "$(" not in text, f"unresolved substitution in {text!r}"
            return text
        name = m.group("name")
        args = shlex.split(m.group("args"))
        if name == "var":
            assert args[0] in variables, f"$(var {args[0]}) is not an argument or let"
            val = variables[args[0]]
        elif name == "find-pkg-share":
            assert args == [wire.PACKAGE]
            val = str(ROOT)                 # the installed share/ mirrors the source tree
        elif name == "eval":
            val = str(eval(args[0], {}, {}))  # noqa: S307 - our own launch file
        else:
            raise AssertionError(f"substitution $({name}) not handled by the test")
        text = text[:m.start()] + val + text[m.end():]
    raise AssertionError("substitution loop")


def _truthy(text: str) -> bool:
    t = text.strip().lower()
    assert t in ("true", "false", "1", "0"), f"condition evaluates to {text!r}"
    return t in ("true", "1")


def xml_args():
    root = ET.parse(XML_FILE).getroot()
    return [(a.get("name"), a.get("default"), a.get("description"))
            for a in root.findall("arg")]


def xml_nodes(overrides: dict) -> list:
    """``[(exec, name, namespace, {param: value})]`` of the active nodes."""
    root = ET.parse(XML_FILE).getroot()
    assert root.tag == "launch"
    variables = {}
    for a in root.findall("arg"):
        variables[a.get("name")] = overrides.get(a.get("name"), a.get("default"))
    nodes = []
    for el in root:
        if el.tag == "let":
            variables[el.get("name")] = _resolve(el.get("value"), variables)
        elif el.tag == "node":
            if el.get("if") is not None and not _truthy(_resolve(el.get("if"), variables)):
                continue
            if el.get("unless") is not None and _truthy(_resolve(el.get("unless"), variables)):
                continue
            assert el.get("pkg") == wire.PACKAGE
            name = _resolve(el.get("name"), variables)
            params = {}
            for p in el.findall("param"):
                if p.get("from") is not None:
                    path = Path(_resolve(p.get("from"), variables))
                    assert path.is_file(), f"<param from> names a missing file {path}"
                    doc = yaml.safe_load(path.read_text())
                    params.update(sim_params.params_file_parameters(doc, name))
                else:
                    assert "$(" not in p.get("name"), "<param name> takes no substitutions"
                    params[p.get("name")] = yaml.safe_load(_resolve(p.get("value"), variables))
            argv = shlex.split(_resolve(el.get("ros_args") or "", variables))
            while argv:
                flag, rule = argv.pop(0), argv.pop(0)
                assert flag == "-p" and ":=" in rule, f"ros_args: {flag} {rule}"
                k, v = rule.split(":=", 1)
                params[k] = yaml.safe_load(v)
            nodes.append((el.get("exec"), name, _resolve(el.get("namespace") or "", variables),
                          params))
    return nodes


def test_xml_launch_file_parses_and_declares_the_python_arguments():
    assert [(n, d) for n, d, _ in xml_args()] == [(n, d) for n, d, _ in LP.ARGUMENTS]
    assert all(desc for _, _, desc in xml_args())


@pytest.mark.parametrize("label,over", SCENARIOS, ids=IDS)
def test_xml_launch_resolves_to_declared_valid_parameters(label, over):
    nodes = xml_nodes(over)
    execs = sorted(n[0] for n in nodes)
    assert execs == ["hums_node", "rotor_sim_node"], f"active nodes: {execs}"
    for exe, name, ns, params in nodes:
        assert exe in CONSOLE_SCRIPTS
        assert ns == over.get("namespace", "")
        if exe == "rotor_sim_node":
            assert name == wire.SIM_NODE
            cfg = sim_config(params)
            assert [f.kind for f in cfg.faults] == expected_faults({**DEFAULTS, **over})
            assert isinstance(params["faults"], list)
            sim = params
        else:
            assert name == wire.HUMS_NODE
            for k in params:
                assert k in HUMS_PARAMETERS or k in RCLPY_BUILTINS, f"hums_node: {k!r}"
            hums = params
    # the XML twin gives the nodes what the Python file gives them
    args = {**DEFAULTS, **over}
    py_sim = LP.sim_parameters(args, str(ROOT))
    assert sim_config(sim) == sim_config(py_sim)
    assert hums == LP.hums_parameters(args)


def test_setup_installs_the_launch_files():
    files = dict(SETUP["data_files"]).get("share/sh60_rotor/launch", [])
    assert sorted(files) == ["launch/rtb_demo.launch.py", "launch/sim_and_hums.launch.py",
                             "launch/sim_and_hums.launch.xml"]


@pytest.mark.parametrize("path", sorted(LAUNCH_DIR.glob("*.launch.*")), ids=lambda p: p.name)
def test_every_node_stops_the_launch_when_it_exits(path):
    """A node that exits (a refused configuration exits 2) shuts the whole launch down with
    a reason, instead of leaving the others running alone: ``on_exit`` on every node action
    (Python: the file's ``stop_launch``, which returns a ``Shutdown`` naming the node and its
    status; XML: ``on_exit="shutdown"``, launch's only XML form)."""
    text = path.read_text()
    if path.suffix == ".xml":
        nodes = ET.fromstring(text).iter("node")
        attrs = [n.get("on_exit") for n in nodes]
        assert attrs and all(a == "shutdown" for a in attrs), attrs
        return
    tree = ast.parse(text, str(path))
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", "") == "Node"]
    on_exit = [next((k.value for k in c.keywords if k.arg == "on_exit"), None) for c in calls]
    assert calls and all(isinstance(v, ast.Name) and v.id == "stop_launch" for v in on_exit)
    imported = {a.name for n in tree.body if isinstance(n, ast.ImportFrom)
                and n.module == "rotor_sim.ros.launch_support" for a in n.names}
    assert "stop_launch" in imported                                  # the one shared helper
    import inspect

    from rotor_sim.ros import launch_support
    assert list(inspect.signature(launch_support.stop_launch).parameters) == \
        ["event", "context"]                                          # launch's on_exit call


@pytest.mark.parametrize("path", sorted(LAUNCH_DIR.glob("*.launch.py")), ids=lambda p: p.name)
def test_a_node_error_fails_the_launch_and_a_clean_exit_shuts_it_down(path, monkeypatch):
    """``stop_launch`` with launch's two actions stood in for (launch is not installable
    here; ``ros2 launch`` itself was run by hand, docs/ros_interface.md): status 0 is a
    ``Shutdown`` naming the node, an error status an ``OpaqueFunction`` raising
    ``NodeFailed`` with that reason (launch then shuts down and exits 1), and an exit while
    the launch is already shutting down does nothing."""
    import sys
    import types
    actions = types.ModuleType("launch.actions")

    class Shutdown:
        def __init__(self, reason=""):
            self.reason = reason

    class OpaqueFunction:
        def __init__(self, function):
            self.function = function
    actions.Shutdown, actions.OpaqueFunction = Shutdown, OpaqueFunction
    launch_pkg = types.ModuleType("launch")
    launch_pkg.actions = actions
    monkeypatch.setitem(sys.modules, "launch", launch_pkg)
    monkeypatch.setitem(sys.modules, "launch.actions", actions)
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    running, stopping = types.SimpleNamespace(is_shutdown=False), \
        types.SimpleNamespace(is_shutdown=True)

    def exited(status):
        return types.SimpleNamespace(process_name="rotor_sim_node-1", returncode=status)
    clean = mod.stop_launch(exited(0), running)
    assert isinstance(clean, Shutdown) and "rotor_sim_node-1 exited with status 0" in clean.reason
    failed = mod.stop_launch(exited(2), running)
    assert isinstance(failed, OpaqueFunction)
    with pytest.raises(mod.NodeFailed, match="rotor_sim_node-1 exited with status 2"):
        failed.function(running)
    assert mod.stop_launch(exited(-2), stopping) is None
    assert mod.stop_launch(exited(2), stopping) is None


def test_aggregator_configuration_groups_each_node_by_its_status_prefix():
    """config/diagnostic_aggregator.yaml: one GenericAnalyzer per node, matching (and
    removing) the status-name prefix ``"<node name>: "`` of wire.status_name; keyed by the
    aggregator node's own name, so no other node of a launch takes its keys; started by
    ``aggregator:=true`` only (default off: no launch import, nothing added)."""
    from rotor_hums.rtb.parameters import RTB_NODE
    doc = yaml.safe_load((ROOT / "config" / LP.AGGREGATOR_CONFIG).read_text())
    assert list(doc) == [LP.AGGREGATOR_NODE_NAME]
    params = doc[LP.AGGREGATOR_NODE_NAME]["ros__parameters"]
    groups = {k: v for k, v in params.items() if isinstance(v, dict)}
    prefixes = sorted(p for g in groups.values() for p in g["find_and_remove_prefix"])
    assert all(g["type"] == "diagnostic_aggregator/GenericAnalyzer" for g in groups.values())
    want = sorted(wire.status_name(n, "") for n in (wire.SIM_NODE, wire.HUMS_NODE, RTB_NODE))
    assert prefixes == want and len(groups) == 3
    assert f"config/{LP.AGGREGATOR_CONFIG}" in {
        f for files in dict(SETUP["data_files"]).values() for f in files}
    assert LP.aggregator_actions({**DEFAULTS}, str(ROOT), "") == []
    xml = [n for n in ET.parse(XML_FILE).getroot().iter("node")
           if n.get("pkg") == LP.AGGREGATOR_PACKAGE]
    assert len(xml) == 1 and xml[0].get("if") == "$(var aggregator)"
    assert xml[0].get("name") == LP.AGGREGATOR_NODE_NAME
