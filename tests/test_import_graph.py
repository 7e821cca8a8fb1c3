"""The packages' modules import each other in one direction: no circle, not even one hidden
by an import inside a function (a circle makes a module's meaning depend on import order)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('phev_core', 'phev_planner', 'phev_ecms', 'phev_plant_sim', 'phev_comparison', 'phev_bringup', 'phev_fleet')


def module_imports():
    """module name -> the project modules it imports anywhere in its source."""
    graph = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package / package).rglob('*.py')):
            parts = path.relative_to(ROOT / package).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            graph[name] = set()
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    targets = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
                elif isinstance(node, ast.Import):
                    targets = [alias.name for alias in node.names]
                else:
                    continue
                graph[name].update(t for t in targets if t.split('.')[0] in PACKAGES)
    # 'from phev_ecms import ecms_core' names a module; 'from phev_ecms.ecms import ECMS' a name in one
    return {name: {t for t in targets if t in graph and t != name} for name, targets in graph.items()}


def find_cycle(graph):
    state, stack = {}, []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for target in sorted(graph[node]):
            if state.get(target) == 'open':
                return stack[stack.index(target):] + [target]
            if target not in state:
                found = visit(target)
                if found:
                    return found
        state[node] = 'done'
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_graph_search_finds_a_planted_circle():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': set()}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set()}) is None


def test_no_module_of_the_project_imports_itself_back_through_others():
    graph = module_imports()
    # an import inside a function is seen: the ROS engine imports the recorder only in _run_one
    assert 'phev_comparison.ros_engine' in graph and 'phev_comparison.recorder' in graph['phev_comparison.ros_engine']
    assert find_cycle(graph) is None, ' -> '.join(find_cycle(graph))


def test_the_comparison_imports_neither_bringup_nor_the_fleet():
    """phev_bringup forwards the comparison's commands and phev_fleet drives its engine, so an
    import back from phev_comparison would make a circle of packages (colcon refuses one)."""
    graph = module_imports()
    back = {name: sorted(t for t in targets if t.split('.')[0] in ('phev_bringup', 'phev_fleet'))
            for name, targets in graph.items() if name.split('.')[0] == 'phev_comparison'}
    assert len(back) > 20 and not any(back.values()), {name: targets for name, targets in back.items() if targets}
    assert 'phev_comparison.commands' in graph['phev_bringup.commands']
    declared = (ROOT / 'phev_comparison' / 'package.xml').read_text()
    assert 'phev_bringup' not in declared and 'phev_fleet' not in declared
