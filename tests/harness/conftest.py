"""Fixtures of the harness tests: stand-in node specs, the interpreter environment for subprocesses."""
import importlib.util
import os
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
STANDIN = HERE / 'standin_node.py'
ROLES = ('io_rack', 'plant', 'reference', 'controller')


def _source_path() -> str:
    """src/<pkg> dirs for packages whose editable install is missing (keeps subprocesses importable)."""
    missing = [p for p in sorted((REPO / 'src').iterdir())
               if p.is_dir() and importlib.util.find_spec(p.name) is None]
    return os.pathsep.join(str(p) for p in missing)


_EXTRA = _source_path()
if _EXTRA:
    sys.path[:0] = _EXTRA.split(os.pathsep)
    os.environ['PYTHONPATH'] = os.pathsep.join(filter(None, [_EXTRA, os.environ.get('PYTHONPATH')]))


def standin_nodes(**parameters_by_node):
    """The NODE_TABLE with every node replaced by its stand-in (same answers/listens)."""
    from dataclasses import replace

    from clamp_harness.launcher import NODE_TABLE
    return [replace(n, command=(sys.executable, str(STANDIN), n.name),
                    parameters=parameters_by_node.get(n.name, {})) for n in NODE_TABLE]


@pytest.fixture
def quiet_log():
    lines = []
    return lines.append
