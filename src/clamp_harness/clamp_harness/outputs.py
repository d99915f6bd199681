"""Output-path safety of the `clamp` command: a run's result is never lost and never overwrites one silently.

* `check_target(path, force, what)`: before any work, refuse an existing target without `--force`
  (OutputExistsError) and a folder the process cannot write into (ConfigError), naming the option.
* `staged(path, force)`: write into a temporary sibling (`<parent>/.<name>.partial-<pid>/<name>`), then move it into
  place in one rename; an existing target (with `force`) is replaced only after the new one is complete. When
  the final move fails the computed result stays under its temporary name and the error names it.
* `unique_default(parent, stem)`: a default output name that two runs started in the same second cannot share
  (`<stem>-<YYYYmmdd-HHMMSS>`, then `-2`, `-3`, ... for the next free one).
* `write_json(path, data, complete, force)`: a JSON file written staged, with its `complete` flag.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

from .errors import ConfigError, OutputExistsError, OutputKeptError


def _nearest_existing(path: Path) -> Path:
    probe = path.parent if str(path.parent) else Path('.')
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def check_target(path: str | Path, force: bool = False, what: str = 'output') -> Path:
    """Refuse `path` up front: exists (without force), its folder not writable, or a file where a folder is."""
    path = Path(path)
    if (path.exists() or path.is_symlink()) and not is_reservation(path):
        if not force:
            raise OutputExistsError(f'{what} {path} exists already; choose another name or pass --force')
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ConfigError(f'{what} {path}: {base} is not a folder')
    try:                       # a real probe: permissions, read-only file systems, quotas (root included)
        handle, probe = tempfile.mkstemp(prefix='.clamp-write-probe-', dir=base)
    except OSError as exc:
        raise ConfigError(f'{what} {path}: folder {base} is not writable ({exc.strerror or exc})') from None
    os.close(handle)
    os.unlink(probe)
    return path


RESERVED = '.clamp-reserved'       # marker inside a folder a run reserved as its default output name


def unique_default(parent: str | Path, stem: str, stamp: str | None = None) -> Path:
    """`parent/<stem>-<timestamp>`, or the first free `...-N`, reserved at once (an empty folder made with an
    exclusive mkdir, holding RESERVED): two runs started in the same second get two names."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    stamp = stamp or time.strftime('%Y%m%d-%H%M%S')
    base = parent / f'{stem}-{stamp}'
    candidate, n = base, 1
    while True:
        try:
            candidate.mkdir()
        except FileExistsError:
            n += 1
            candidate = parent / f'{base.name}-{n}'
            continue
        (candidate / RESERVED).write_text(str(os.getpid()))
        return candidate


def is_reservation(path: Path) -> bool:
    """`path` is a folder this process reserved by `unique_default` and left empty."""
    marker = path / RESERVED
    try:
        return sorted(os.listdir(path)) == [RESERVED] and marker.read_text() == str(os.getpid())
    except OSError:
        return False


def release(path: Path) -> None:
    """Remove this process's empty reservation of `path` (before a writer that wants to create it)."""
    if is_reservation(path):
        (path / RESERVED).unlink()
        path.rmdir()


def partial_name(path: Path) -> Path:
    """The temporary location of `path` while it is written: `<parent>/.<name>.partial-<pid>/<name>` (the
    output keeps its own name inside, e.g. a bag's `<name>.mcap`)."""
    return path.parent / f'.{path.name}.partial-{os.getpid()}' / path.name


@contextmanager
def staged(path: str | Path, force: bool = False, what: str = 'output') -> Iterator[Path]:
    """Yield a temporary path beside `path`; on a normal exit move it into place (atomically, one rename).

    Call `check_target` before the work: here an existing target found at the end (without force) keeps
    the new result under its temporary name instead of losing it.
    An exception inside the block removes the temporary output and propagates. When the final move fails,
    the temporary output is kept and an OSError names where it is."""
    path = Path(path)
    made = _nearest_existing(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_name(path)
    if tmp.parent.exists():
        _remove(tmp.parent)
    tmp.parent.mkdir()
    try:
        yield tmp
    except BaseException:
        _remove(tmp.parent)
        _remove_empty_parents(path.parent, made)
        release(path)
        raise
    if not tmp.exists():
        _remove(tmp.parent)
        return
    old = None
    release(path)
    try:
        if path.exists() or path.is_symlink():
            if not force:      # appeared while the work ran (another run): keep ours under its own name
                raise OutputKeptError(f'{what} {path} appeared while this command ran; '
                                      f'the result is kept in {tmp}')
            old = path.parent / f'.{path.name}.old-{os.getpid()}'
            os.replace(path, old)
        os.replace(tmp, path)
    except OutputKeptError:
        raise
    except OSError as exc:
        if old is not None and not path.exists():
            os.replace(old, path)
        raise OutputKeptError(f'{what} {path} could not be written ({exc.strerror or exc}); '
                              f'the result is kept in {tmp}') from exc
    _remove(tmp.parent)
    if old is not None:
        _remove(old)


def _remove_empty_parents(folder: Path, stop: Path) -> None:
    """Remove the folders `staged` made for an output that was not written (up to the one that existed)."""
    while folder != stop and folder != folder.parent:
        try:
            folder.rmdir()
        except OSError:
            return
        folder = folder.parent


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def write_json(path: str | Path, data: Mapping[str, Any], complete: bool, force: bool = False,
               what: str = 'output') -> Path:
    """`data` plus `complete` as indented JSON at `path`, written staged (never half a file in place)."""
    from .jsonout import plain   # noqa: PLC0415
    with staged(path, force, what) as tmp:
        tmp.write_text(json.dumps({**plain(dict(data)), 'complete': bool(complete)}, indent=2,
                                  allow_nan=False) + '\n')
    return Path(path)
