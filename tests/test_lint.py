"""The project's Python passes its lint (ruff.toml: pyflakes, syntax errors, lines over 120
characters): an unused import, an undefined name, a name read after its except block ends
or a line too long fails here."""

import subprocess
import sys

from conftest import ROOT

SOURCES = ['phev_core', 'phev_planner', 'phev_ecms', 'phev_plant_sim', 'phev_comparison', 'phev_bringup', 'phev_fleet',
           'phev_msgs', 'tests', 'tools', 'bench']


def test_the_sources_pass_the_lint():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'concise',
                             *SOURCES], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]


def test_the_lint_finds_what_it_is_for(tmp_path):
    """The same command on a file with an unused import, an undefined name and a line of 121
    characters fails, naming all three."""
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\n\n\ndef f():\n    return undefined_name\n\n\nLONG = ' + repr('x' * 112) + '\n')
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'concise',
                             '--config', str(ROOT / 'ruff.toml'), str(bad)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 1 and 'F401' in result.stdout and 'F821' in result.stdout, result.stdout
    assert 'E501 Line too long (121 > 120)' in result.stdout, result.stdout
