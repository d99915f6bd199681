"""Compiled builds of the 1 kHz modules, and the guard that keeps a stale build from being imported.

The per-tick code (the four cores and the in-process loop) is plain Python. `scripts/build_ext.py` can compile
those modules with Cython, in place: ``plant.cpython-311-x86_64-linux-gnu.so`` beside ``plant.py``. Python
imports such an extension before the source. The build also writes one manifest per package, ``_compiled.json``
(`MANIFEST`). The manifest holds the sha256 of each module's build inputs at build time: its ``.py`` and, where
there is one, the augmenting ``.pxd`` beside it (C types for the compiled build only; the ``.py`` never needs
it).

In an editable install, the source is edited in place and the extension beside it goes stale. Each package's
``__init__`` therefore calls :func:`prefer_fresh_builds` before anything of the package is imported. A module is
imported from its ``.py`` instead of its extension when:

* its ``.py`` or ``.pxd`` no longer matches the manifest (edited since the build);
* the manifest lacks it (an interrupted build);
* ``CLAMP_PURE_PYTHON=1`` is set (`PURE_ENV`), for every module.

Either way the module's code is the same. The compiled and the pure runs are equal sample for sample
(``tests/harness/test_compiled.py``): the arithmetic is IEEE double either way, and the C code is built with
``-ffp-contract=off``, so no fused multiply-add changes a rounding.
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
import warnings
from pathlib import Path

MANIFEST = '_compiled.json'
PURE_ENV = 'CLAMP_PURE_PYTHON'


def build_sha256(package_dir: Path, module: str) -> str:
    """sha256 of what a module's extension is built from: ``module.py``, then ``module.pxd`` if there is one."""
    h = hashlib.sha256(Path(package_dir, f'{module}.py').read_bytes())
    pxd = Path(package_dir, f'{module}.pxd')
    if pxd.is_file():
        h.update(b'\0pxd\0' + pxd.read_bytes())
    return h.hexdigest()


def extension_path(package_dir: Path, module: str) -> Path | None:
    """The extension module built for ``module`` in ``package_dir`` for this interpreter, if there is one."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = Path(package_dir) / f'{module}{suffix}'
        if p.is_file():
            return p
    return None


def read_manifest(package_dir: Path) -> dict[str, str]:
    """module -> sha256 of its source when it was compiled; empty when nothing was compiled. A manifest that
    does not parse counts as empty (every extension beside it is then unknown, hence imported from source)."""
    path = Path(package_dir) / MANIFEST
    try:
        data = json.loads(path.read_text())
        modules = data['modules']
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return {str(k): str(v) for k, v in modules.items()} if isinstance(modules, dict) else {}


def stale_builds(package_dir: Path, pure: bool = False) -> dict[str, str]:
    """module -> why its extension must not be used, for every module of ``package_dir`` that has one."""
    package_dir = Path(package_dir)
    manifest = read_manifest(package_dir)
    reasons = {}
    for py in sorted(package_dir.glob('*.py')):
        module = py.stem
        if extension_path(package_dir, module) is None:
            continue
        if pure:
            reasons[module] = f'{PURE_ENV} is set'
        elif module not in manifest:
            reasons[module] = f'not in {MANIFEST} (an interrupted build)'
        elif manifest[module] != build_sha256(package_dir, module):
            reasons[module] = f'{py.name} or its .pxd changed since it was compiled'
    return reasons


class SourceFinder:
    """Meta path finder that imports the listed modules from their ``.py`` (the extension beside it is skipped)."""

    def __init__(self, sources: dict[str, Path]):
        self.sources = dict(sources)

    def find_spec(self, fullname, path=None, target=None):
        source = self.sources.get(fullname)
        if source is None:
            return None
        return importlib.util.spec_from_file_location(fullname, source)


def prefer_fresh_builds(package: str, package_dir: str, environ=None) -> dict[str, str]:
    """Call from a package's ``__init__`` (first): its stale extensions are bypassed (a `SourceFinder` on
    ``sys.meta_path``), with one warning naming them unless ``CLAMP_PURE_PYTHON=1`` asked for it. Returns
    module -> reason for the bypassed ones."""
    environ = os.environ if environ is None else environ
    pure = environ.get(PURE_ENV, '') not in ('', '0')
    reasons = stale_builds(Path(package_dir), pure)
    if reasons:
        sys.meta_path.insert(0, SourceFinder({f'{package}.{m}': Path(package_dir) / f'{m}.py' for m in reasons}))
        if not pure:
            warnings.warn(f'{package}: compiled modules imported from source instead: '
                          + '; '.join(f'{m} ({why})' for m, why in reasons.items())
                          + '. Rebuild: bash scripts/setup.sh', RuntimeWarning, stacklevel=2)
    return reasons
