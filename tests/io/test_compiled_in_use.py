"""The compiled build is in use when it should be, and a build that fails says so (scripts/build_ext.py).

With Cython and a C compiler present and the pure build not asked for, every module of build_ext's COMPILED table
imports from its fresh extension (set-up fails otherwise: build_ext exits 1 when a module does not compile);
with CLAMP_PURE_PYTHON=1 every one imports from its .py. No skip: one of the two is asserted."""
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

from clamp_io.compiled import PURE_ENV

ROOT = Path(__file__).resolve().parents[2]


def _build_ext():
    spec = importlib.util.spec_from_file_location('build_ext_script', ROOT / 'scripts' / 'build_ext.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _module_files(pure: bool) -> dict:
    names = [f'{p}.{m}' for p, ms in _build_ext().COMPILED.items() for m in ms]
    env = {k: v for k, v in os.environ.items() if k != PURE_ENV}
    if pure:
        env[PURE_ENV] = '1'
    code = ('import importlib, json, sys, warnings\nwarnings.simplefilter("error", RuntimeWarning)\n'
            f'print(json.dumps({{n: importlib.import_module(n).__file__ for n in {names!r}}}))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]     # a stale build warns (an error here): not in use
    return json.loads(out.stdout)


def _can_compile() -> bool:
    cc = (sysconfig.get_config_var('CC') or 'cc').split()[0]
    return importlib.util.find_spec('Cython') is not None and shutil.which(cc) is not None


def test_every_listed_module_runs_compiled_unless_the_pure_build_was_asked_for():
    pure_asked = os.environ.get(PURE_ENV, '') not in ('', '0')
    files = _module_files(pure=pure_asked)
    if _can_compile() and not pure_asked:
        not_compiled = {n: f for n, f in files.items() if not f.endswith('.so')}
        assert not_compiled == {}, f'compiled build expected (bash scripts/setup.sh): {not_compiled}'
    else:
        assert all(f.endswith('.py') for f in files.values()), files


def test_the_pure_build_imports_every_module_from_source():
    files = _module_files(pure=True)
    assert all(f.endswith('.py') for f in files.values()), files


def test_a_module_that_does_not_compile_fails_the_build(tmp_path, monkeypatch, capsys):
    mod = _build_ext()
    pkg = tmp_path / 'src' / 'brokenpkg' / 'brokenpkg'
    pkg.mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'bad.py').write_text('def f(:\n    pass\n')
    monkeypatch.setattr(mod, 'ROOT', tmp_path)
    monkeypatch.setattr(mod, 'SRC', tmp_path / 'src')
    monkeypatch.setattr(mod, 'COMPILED', {'brokenpkg': ('bad',)})
    monkeypatch.chdir(tmp_path)
    assert mod.build([('brokenpkg', 'bad')], 1) == 1
    assert 'build_ext:' in capsys.readouterr().err
    assert not (pkg / '_compiled.json').exists()


def test_the_pure_build_asked_for_compiles_nothing_and_succeeds(monkeypatch):
    mod = _build_ext()
    monkeypatch.setattr(mod, 'wanted', lambda force: (_ for _ in ()).throw(AssertionError('compiling')))
    assert mod.main(['--pure']) == 0
