"""The registries and the layering: law and planner-method tables against the message
constants, the runner's strategies against both, and which package imports which."""

import ast
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

from conftest import ROOT
from phev_comparison.strategies import RUN_STRATEGIES
from phev_core.plan import PLAN_METHODS
from phev_ecms.equivalence import LAWS
from phev_msgs.msg import DischargePlan, PlantState, PowertrainCommand
from phev_planner.methods import PLANNER_METHODS
from phev_core import topics


def message_constants(msg_class, prefix):
    return {name: getattr(msg_class, name) for name in dir(msg_class) if name.startswith(prefix)}


def test_plan_methods_are_the_message_constants():
    constants = message_constants(DischargePlan, 'METHOD_')
    assert {m.msg_constant: m.msg_id for m in PLAN_METHODS.values()} == constants
    assert list(PLANNER_METHODS) == list(PLAN_METHODS)


def test_laws_are_the_strategy_constants():
    constants = message_constants(PowertrainCommand, 'STRATEGY_')
    assert {f'STRATEGY_{law.name.upper()}': law.strategy_id for law in LAWS.values()} == constants
    for law in LAWS.values():
        assert set(law.plan_methods) <= set(PLAN_METHODS), law.name


def test_run_strategies_follow_plans_their_law_accepts():
    for strategy in RUN_STRATEGIES.values():
        law = LAWS[strategy.law]
        assert strategy.plan_method in PLAN_METHODS
        assert not law.plan_methods or strategy.plan_method in law.plan_methods, strategy.name


def test_ecms_variants_set_only_parameters_the_ecms_node_declares():
    from phev_comparison.strategies import CONTROLLERS
    from phev_ecms.node_parameters import PARAMETERS

    declared = {name: default for name, default, *_ in PARAMETERS}
    assert CONTROLLERS[''] == ()
    for controller, parameters in CONTROLLERS.items():
        for name, value in parameters:
            assert name in declared and type(value) is type(declared[name]), (controller, name)
    for strategy in RUN_STRATEGIES.values():
        assert strategy.controller in CONTROLLERS, strategy.name
        # a variant's calibrated plan has a folder of its own: one plan, one calibration, one controller
        assert (strategy.plan_key == strategy.plan_method) == (strategy.controller == ''), strategy.name


def test_fleet_strategies_are_rows_of_the_commute_s_table():
    from phev_fleet.evaluation import STRATEGIES

    for strategy in STRATEGIES:
        assert RUN_STRATEGIES[strategy.name] is strategy, strategy.name          # one name, one row
    # the results are keyed by strategy: two plans under one law must not share a name
    assert len({s.name for s in STRATEGIES}) == len({s.label for s in STRATEGIES}) == len(STRATEGIES)
    assert {s.plan_method for s in STRATEGIES if s.law == 'cost_to_go_calibrated'} == {'dp', 'dp_expected'}


def test_topic_table_types_are_the_messages():
    assert topics.STATE.msg_class() is PlantState
    assert topics.COMMAND.msg_class() is PowertrainCommand
    assert topics.PLAN.msg_class() is DischargePlan
    assert all(not t.name.startswith('/') for t in topics.RUN_TOPICS)       # relative: remappable
    assert topics.STATE.matches('/phev/plant/state') and topics.STATE.matches('/car7/phev/plant/state')
    assert not topics.STATE.matches('/phev/plant/state_raw')


def test_importing_the_ecms_node_loads_neither_the_optimisers_nor_the_plant():
    # (numba itself loads scipy.linalg for its np.linalg support; the optimisers are cvxpy and scipy.optimize)
    code = ("import sys, phev_ecms.ecms_node; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'cvxpy', 'phev_planner', 'phev_plant_sim'} "
            "| {m for m in sys.modules if m.startswith('scipy.optimize')}))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == '[]'


def test_the_node_parameter_tables_the_library_engine_reads_load_no_rclpy():
    code = ("import sys, phev_ecms.node_parameters, phev_planner.node_parameters, phev_comparison.run_spec; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces')))")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == '[]'


SIBLINGS = ('phev_planner', 'phev_ecms', 'phev_plant_sim')
PROJECT = ('phev_core', 'phev_msgs') + SIBLINGS + ('phev_comparison', 'phev_bringup', 'phev_fleet')


def imported_packages(package):
    found = set()
    for path in (ROOT / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module.split('.')[0])
    return found


def declared_dependencies(package):
    tree = ElementTree.parse(ROOT / package / 'package.xml')
    return {e.text for tag in ('depend', 'exec_depend') for e in tree.getroot().iter(tag)}


@pytest.mark.parametrize('package', SIBLINGS + ('phev_core',))
def test_layering(package):
    uses = imported_packages(package) & set(PROJECT)
    allowed = {'phev_core', 'phev_msgs', package}
    assert uses <= allowed, f"{package} imports {sorted(uses - allowed)}"
    assert declared_dependencies(package) & set(PROJECT) <= allowed


@pytest.mark.parametrize('package', PROJECT[1:])
def test_package_xml_declares_the_project_packages_it_imports(package):
    uses = (imported_packages(package) & set(PROJECT)) - {package}
    missing = sorted(uses - declared_dependencies(package))
    assert not missing, f"{package}/package.xml misses {missing}"


# The rosdep key of each third-party module the packages import (ros/rosdistro's
# rosdep/python.yaml and base.yaml), ROS packages by their own name.
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml', 'numba': 'python3-numba',
               'matplotlib': 'python3-matplotlib', 'cvxpy': 'python3-cvxpy-pip', 'rosbags': 'python3-rosbags-pip',
               'pytest': 'python3-pytest'}
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'ament_index_python', 'rosgraph_msgs', 'launch', 'launch_ros'}


def pip_only(package):
    """The modules a package.xml says have no rosdep key: '<!-- no rosdep key (...): a b; ...'."""
    import re

    text = (ROOT / package / 'package.xml').read_text()
    return {name for match in re.finditer(r'no rosdep key \([^)]*\): ([^;]*);',
                                          text) for name in match.group(1).split()}


@pytest.mark.parametrize('package', PROJECT[2:] + ('phev_core',))
def test_every_import_is_declared_with_its_rosdep_key_or_documented(package):
    """Each third-party import outside tests is a package.xml dependency under its rosdep
    key, or listed in the package.xml's 'no rosdep key' comment; and every python3-* key a
    package declares is still imported (no drift either way)."""
    imported = imported_packages(package) - set(sys.stdlib_module_names) - set(PROJECT)
    declared = declared_dependencies(package)
    unknown = imported - set(ROSDEP_KEYS) - ROS_PACKAGES - pip_only(package)
    assert not unknown, (f"{package} imports {sorted(unknown)}: add its rosdep key to ROSDEP_KEYS or a "
                         "'no rosdep key' comment")
    missing = {m for m in imported if m in ROSDEP_KEYS and ROSDEP_KEYS[m] not in declared} | \
              {m for m in imported & ROS_PACKAGES if m not in declared}
    assert not missing, f"{package}/package.xml lacks {sorted(ROSDEP_KEYS.get(m, m) for m in missing)}"
    keys = {key for key in declared if key.startswith('python3-') and key != 'python3-pytest'}
    stale = keys - {ROSDEP_KEYS[m] for m in imported if m in ROSDEP_KEYS}
    assert not stale, f"{package}/package.xml declares {sorted(stale)}, which it does not import"
    assert pip_only(package) <= imported, f"{package}: 'no rosdep key' lists {sorted(pip_only(package) - imported)}"


def test_the_suite_declares_what_it_imports_as_test_dependencies():
    """tests/ is the test-only package phev_tests (colcon test runs it): each package and
    third-party module the suite imports is a test_depend (under its rosdep key), or listed
    in its 'no rosdep key' comment; nothing declared is unused."""
    local = {path.stem for path in (ROOT / 'tests').glob('*.py')} | {'reference_results', 'fastsim_check'}  # tools/
    imported = set()
    for path in set((ROOT / 'tests').glob('*.py')) - {ROOT / 'tests' / 'setup.py'}:     # setup.py: the build's
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split('.')[0])
    imported -= set(sys.stdlib_module_names) | local
    tree = ElementTree.parse(ROOT / 'tests' / 'package.xml')
    declared = {e.text for e in tree.getroot().iter('test_depend')}
    needed = {ROSDEP_KEYS.get(m, m) for m in imported if m in ROSDEP_KEYS or m in ROS_PACKAGES or m in PROJECT}
    unknown = imported - set(ROSDEP_KEYS) - ROS_PACKAGES - set(PROJECT) - pip_only('tests')
    assert tree.getroot().findtext('name') == 'phev_tests'
    assert not unknown, f"tests import {sorted(unknown)}: add its rosdep key or a 'no rosdep key' comment"
    assert needed <= declared, f"tests/package.xml lacks {sorted(needed - declared)}"
    assert declared - needed <= {'python3-pytest'} | set(PROJECT), \
        f"tests/package.xml declares {sorted(declared - needed)}"
    assert set(PROJECT) <= declared, "the suite tests every package: each is a test_depend"
    assert pip_only('tests') <= imported
