"""The project's Python passes its lint (ruff.toml: pyflakes and syntax errors): an unused
import, an undefined name or a name read after its except block ends fails here."""

import subprocess
import sys

from conftest import ROOT

SOURCES = ['phev_core', 'phev_planner', 'phev_ecms', 'phev_plant_sim', 'phev_bringup', 'phev_fleet', 'phev_msgs',
           'tests', 'tools', 'bench']


def test_the_sources_pass_the_lint():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'concise',
                             *SOURCES], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]


def test_the_lint_finds_what_it_is_for(tmp_path):
    """The same command on a file with an unused import and an undefined name fails, naming both."""
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\n\n\ndef f():\n    return undefined_name\n')
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'concise',
                             '--config', str(ROOT / 'ruff.toml'), str(bad)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 1 and 'F401' in result.stdout and 'F821' in result.stdout, result.stdout
