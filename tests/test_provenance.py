"""phev_core.provenance.source_version: the commit the written figures name."""

import subprocess

from phev_core.provenance import source_version


def git(root, *args):
    subprocess.run(['git', '-c', 'user.name=test', '-c', 'user.email=test@example.org', *args], cwd=root, check=True,
                   capture_output=True)


def test_the_commit_and_whether_tracked_files_changed(tmp_path):
    git(tmp_path, 'init', '-q')
    (tmp_path / 'a.txt').write_text('one\n')
    git(tmp_path, 'add', 'a.txt')
    git(tmp_path, 'commit', '-q', '-m', 'first')
    branch = (tmp_path / '.git' / 'HEAD').read_text().split('ref: ')[1].strip()
    full = (tmp_path / '.git' / branch).read_text().strip()             # the commit, read without git
    version = source_version(tmp_path)
    assert 7 <= len(version) < 40 and full.startswith(version)
    (tmp_path / 'new.txt').write_text('untracked\n')
    assert source_version(tmp_path) == version                          # an untracked file changes nothing
    (tmp_path / 'a.txt').write_text('two\n')
    assert source_version(tmp_path) == version + ' (with uncommitted changes)'


def test_outside_a_checkout_it_is_unknown(tmp_path):
    assert source_version(tmp_path) == 'unknown'
