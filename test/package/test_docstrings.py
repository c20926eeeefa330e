"""Docstrings and docs name modules that exist: no name left from before a module moved."""
from __future__ import annotations

import importlib
import re

import pytest

from conftest import ROOT

PACKAGE = ROOT / 'circumnav_ros'
FOLDERS = sorted(p.name for p in PACKAGE.iterdir() if (p / '__init__.py').exists())
# ``sim.fleet``, ``core.law.Law``, ``circumnav_ros.sim.plant.step``: a folder, then names
REFERENCE = re.compile(r'`(?:circumnav_ros\.)?((?:%s)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)'
                       % '|'.join(FOLDERS))


# ``core/damping.py``, sim/batch.py, circumnav_ros/nodes/controller.py: a file of a folder
PATH = re.compile(r'(?<![\w/.])(?:circumnav_ros/)?((?:%s)/[a-z_0-9]+)(?:\.py)?(?![\w.])'
                  % '|'.join(FOLDERS))


def references(text: str) -> set[str]:
    """Return the dotted names in backticks that start with a folder of the package."""
    return {n for n in REFERENCE.findall(text) if n.rsplit('.', 1)[-1] not in ('py', 'yaml')}


def resolves(name: str) -> bool:
    """Tell whether ``name`` is a module of the package, or an attribute of one (nested too)."""
    parts = name.split('.')
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module('circumnav_ros.' + '.'.join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


SOURCES = (sorted(PACKAGE.rglob('*.py')) + sorted((ROOT / 'launch').glob('*.py'))
           + [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md')))


@pytest.mark.parametrize('path', SOURCES, ids=[str(p.relative_to(ROOT)) for p in SOURCES])
def test_every_module_a_docstring_names_exists(path):
    text = path.read_text()
    missing = sorted(n for n in references(text) if not resolves(n))
    missing += sorted(p for p in set(PATH.findall(text))
                      if not (PACKAGE / f'{p}.py').exists() and not (PACKAGE / p).is_dir())
    assert missing == [], f'{path.relative_to(ROOT)} names {missing}'
