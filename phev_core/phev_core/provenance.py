"""Where a written figure came from: the git commit of the source tree that computed it, for
the files the tools write (docs/results.md, docs/decomposition.md, docs/benchmarks.md)."""

import subprocess


def source_version(root):
    """The short commit of the git checkout at ``root``, followed by ' (with uncommitted
    changes)' when a tracked file differs from it; 'unknown' outside a checkout or without git."""
    def git(*args):
        try:
            return subprocess.run(['git', *args], cwd=root, capture_output=True, text=True, timeout=30).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ''
    commit = git('rev-parse', '--short', 'HEAD') or 'unknown'
    dirty = commit != 'unknown' and git('status', '--porcelain', '--untracked-files=no')
    return commit + (' (with uncommitted changes)' if dirty else '')
