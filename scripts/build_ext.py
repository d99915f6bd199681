#!/usr/bin/env python3
"""Compile the 1 kHz modules with Cython, in place (the editable install then imports the extensions).

    .venv/bin/python scripts/build_ext.py [--force] [--jobs 2] [--clean] [--pure]

The modules stay plain Python. This only makes them faster: the in-process loop runs about twice as fast
(benchmarks/inprocess_rtf.py prints both builds). A module is rebuilt only when its source changed since its
last build. The package's ``_compiled.json`` records the sha256 of each one's .py and .pxd (`clamp_io.compiled`), and the
manifest is written once the batch is built. An interrupted build thus leaves earlier builds in use and the
new ones unused.

A build that fails fails loudly: without Cython or a C compiler, or when a module that should compile does not
(no extension beside it afterwards), the script names it on stderr and exits 1 (set-up and CI fail with it).
Only the pure build asked for (``--pure`` or ``CLAMP_PURE_PYTHON=1``) skips compiling and exits 0.

Compiler settings: ``-ffp-contract=off`` (no fused multiply-add, so the same roundings as the interpreter), the
directives of `DIRECTIVES` (Python semantics: division checks, wraparound, bounds checks all kept).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / 'src'
sys.path.insert(0, str(SRC / 'clamp_io'))
from clamp_io.compiled import MANIFEST, PURE_ENV, build_sha256, extension_path, read_manifest  # noqa: E402

# package -> the modules on the 1 kHz path (benchmarks/inprocess_rtf.py: what each tick runs)
COMPILED = {
    'clamp_io': ('converters', 'rack', 'telegram', 'topics'),
    'clamp_plant': ('plant', 'kernel', 'contact', 'actuators', 'telemetry', 'lookup', 'reduced'),
    'clamp_reference': ('profile', 'setpoint'),
    'clamp_controller': ('controller', 'pid', 'estimators', 'supervisor', 'feedforward', 'lockstep', 'telegrams'),
    'clamp_harness': ('loop',),
}
DIRECTIVES = {'language_level': 3, 'binding': True, 'annotation_typing': False}
CFLAGS = ['-O2', '-ffp-contract=off']


def package_dir(package: str) -> Path:
    return SRC / package / package


def wanted(force: bool) -> list[tuple[str, str]]:
    """(package, module) whose extension is missing or older than its source (all of them with ``force``)."""
    out = []
    for package, modules in COMPILED.items():
        d = package_dir(package)
        manifest = read_manifest(d)
        for m in modules:
            fresh = extension_path(d, m) is not None and manifest.get(m) == build_sha256(d, m)
            if force or not fresh:
                out.append((package, m))
    return out


def write_manifests(built: list[tuple[str, str]], shas: dict) -> None:
    for package in sorted({p for p, _ in built}):
        d = package_dir(package)
        modules = read_manifest(d)
        modules.update({m: shas[(p, m)] for p, m in built if p == package})
        text = json.dumps({'built_by': 'scripts/build_ext.py', 'modules': dict(sorted(modules.items()))}, indent=1)
        (d / MANIFEST).write_text(text + '\n')


def clean() -> int:
    n = 0
    for package, modules in COMPILED.items():
        d = package_dir(package)
        for m in modules:
            p = extension_path(d, m)
            if p is not None:
                p.unlink()
                n += 1
        (d / MANIFEST).unlink(missing_ok=True)
    print(f'build_ext: removed {n} extension modules', file=sys.stderr)
    return 0


def build(todo: list[tuple[str, str]], jobs: int) -> int:
    try:
        from Cython.Build import cythonize
        from setuptools import Distribution, Extension
    except ImportError as exc:
        print(f'build_ext: cannot compile ({exc}); install Cython, or ask for the pure build with --pure or '
              f'{PURE_ENV}=1', file=sys.stderr)
        return 1
    shas = {(p, m): build_sha256(package_dir(p), m) for p, m in todo}   # what is compiled now
    t0 = time.monotonic()
    print(f'build_ext: compiling {len(todo)} modules ({", ".join(f"{p}.{m}" for p, m in todo)})', file=sys.stderr)
    exts = [Extension(f'{p}.{m}', [str((package_dir(p) / f'{m}.py').relative_to(ROOT))], extra_compile_args=CFLAGS)
            for p, m in todo]
    try:
        dist = Distribution({'ext_modules': cythonize(exts, compiler_directives=DIRECTIVES, build_dir='build/cython',
                                                      nthreads=jobs, quiet=True),
                             'package_dir': {p: str(package_dir(p).relative_to(ROOT)) for p in COMPILED}})
        cmd = dist.get_command_obj('build_ext')
        cmd.inplace = True
        cmd.parallel = jobs
        cmd.build_temp = 'build/cython/temp'
        cmd.ensure_finalized()
        cmd.run()
    except Exception as exc:      # a Cython error, no compiler, no Python headers
        print(f'build_ext: the build failed ({type(exc).__name__}: {exc}); fix it, or ask for the pure build with '
              f'--pure or {PURE_ENV}=1', file=sys.stderr)
        return 1
    missing = [f'{p}.{m}' for p, m in todo if extension_path(package_dir(p), m) is None]
    if missing:
        print(f'build_ext: not compiled: {", ".join(missing)}', file=sys.stderr)
        return 1
    write_manifests(todo, shas)
    print(f'build_ext: {len(todo)} modules compiled in {time.monotonic() - t0:.0f} s', file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--force', action='store_true', help='rebuild every module')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--clean', action='store_true', help='remove the extensions (the modules run as Python)')
    ap.add_argument('--pure', action='store_true', help=f'the pure-Python build: compile nothing (as {PURE_ENV}=1)')
    a = ap.parse_args(argv)
    if a.clean:
        return clean()
    if a.pure or os.environ.get(PURE_ENV, '') not in ('', '0'):
        print('build_ext: the pure-Python build asked for: nothing compiled', file=sys.stderr)
        return 0
    os.chdir(ROOT)
    todo = wanted(a.force)
    if not todo:
        return 0
    return build(todo, max(1, a.jobs))


if __name__ == '__main__':
    sys.exit(main())
