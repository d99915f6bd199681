"""The stale-build guard of clamp_io.compiled on a throw-away package: an extension whose source changed since
its build, that its manifest lacks, or that CLAMP_PURE_PYTHON bypasses is imported from the .py instead."""
import importlib
import importlib.machinery
import json
import sys
import warnings

import pytest

from clamp_io.compiled import MANIFEST, PURE_ENV, SourceFinder, build_sha256, stale_builds

SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]


def _package(tmp_path, name, manifest=None):
    """A package with module ``mod`` (source) and a bogus extension beside it: importing that would fail."""
    d = tmp_path / name
    d.mkdir()
    (d / '__init__.py').write_text('from clamp_io.compiled import prefer_fresh_builds\n'
                                   'prefer_fresh_builds(__name__, __path__[0])\n')
    (d / 'mod.py').write_text('ANSWER = 42\n')
    (d / 'plain.py').write_text('ANSWER = 7\n')                 # no extension: never diverted
    (d / f'mod{SUFFIX}').write_bytes(b'not an extension module')
    if manifest is not None:
        (d / MANIFEST).write_text(json.dumps({'modules': manifest(d)}))
    return d


@pytest.fixture
def importable(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(PURE_ENV, raising=False)          # the suite may itself run with CLAMP_PURE_PYTHON=1
    before = list(sys.meta_path)
    yield
    sys.meta_path[:] = before
    for name in [n for n in sys.modules if n.startswith('guardpkg')]:
        del sys.modules[name]


def test_a_fresh_build_is_kept_and_a_changed_source_is_not(tmp_path):
    d = _package(tmp_path, 'fresh', lambda d: {'mod': build_sha256(d, 'mod')})
    assert stale_builds(d) == {}
    (d / 'mod.py').write_text('ANSWER = 43\n')
    assert stale_builds(d) == {'mod': 'mod.py or its .pxd changed since it was compiled'}
    (d / 'mod.py').write_text('ANSWER = 42\n')
    assert stale_builds(d) == {}
    (d / 'mod.pxd').write_text('cdef int x\n')                 # a new augmenting .pxd: another build
    assert list(stale_builds(d)) == ['mod']
    assert stale_builds(d, pure=True) == {'mod': f'{PURE_ENV} is set'}


def test_an_extension_the_manifest_lacks_or_a_broken_manifest_counts_as_stale(tmp_path):
    d = _package(tmp_path, 'nomanifest')
    assert stale_builds(d) == {'mod': f'not in {MANIFEST} (an interrupted build)'}
    (d / MANIFEST).write_text('{not json')
    assert list(stale_builds(d)) == ['mod']


def test_a_stale_module_imports_from_source_with_a_warning_naming_it(tmp_path, importable):
    _package(tmp_path, 'guardpkg_stale', lambda d: {'mod': '0' * 64})
    with pytest.warns(RuntimeWarning, match=r'guardpkg_stale: .*mod \(mod.py or its .pxd changed since it was compiled\)'):
        pkg = importlib.import_module('guardpkg_stale')
    assert importlib.import_module('guardpkg_stale.mod').ANSWER == 42      # the .py, not the bogus extension
    assert importlib.import_module('guardpkg_stale.plain').ANSWER == 7
    assert pkg.__name__ == 'guardpkg_stale'


def test_pure_python_asked_for_imports_every_module_from_source_silently(tmp_path, importable, monkeypatch):
    monkeypatch.setenv(PURE_ENV, '1')
    _package(tmp_path, 'guardpkg_pure', lambda d: {'mod': build_sha256(d, 'mod')})
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        importlib.import_module('guardpkg_pure')
    assert importlib.import_module('guardpkg_pure.mod').ANSWER == 42


def test_the_finder_only_answers_for_its_modules(tmp_path):
    (tmp_path / 'x.py').write_text('')
    finder = SourceFinder({'a.x': tmp_path / 'x.py'})
    assert finder.find_spec('a.y') is None
    spec = finder.find_spec('a.x')
    assert spec.name == 'a.x' and spec.origin == str(tmp_path / 'x.py')
