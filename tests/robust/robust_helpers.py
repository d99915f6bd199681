"""Helpers of the robustness tests: the `clamp` command in a subprocess, measurement copies with one edit."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

SRC = Path(os.environ.get('CLAMP_MEASUREMENTS', '/work/shared/measurements'))


def clamp(*args, cwd=None, timeout=300):
    """(exit code, stdout, stderr) of `clamp ARGS`."""
    proc = subprocess.run([sys.executable, '-m', 'clamp_harness.cli', *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)
    return proc.returncode, proc.stdout, proc.stderr


def error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def last_line(stdout: str) -> str:
    lines = [line for line in stdout.splitlines() if line.strip()]
    return lines[-1] if lines else ''


def copy_measurement(dst_dir: Path, rec: str = 'M03', sidecar_edit=None, column_edit=None) -> Path:
    """A copy of a shared recording in dst_dir; sidecar_edit(dict) edits the sidecar, column_edit(name, text)
    -> text edits every cell of the CSV (name: the column)."""
    csv_path = dst_dir / f'{rec}.csv'
    side = json.loads((SRC / f'{rec}.json').read_text())
    if sidecar_edit is not None:
        sidecar_edit(side)
    (dst_dir / f'{rec}.json').write_text(json.dumps(side))
    if column_edit is None:
        shutil.copy(SRC / f'{rec}.csv', csv_path)
    else:
        lines = (SRC / f'{rec}.csv').read_text().splitlines()
        header = lines[0].split(',')
        out = [lines[0]]
        for line in lines[1:]:
            cells = line.split(',')
            out.append(','.join(column_edit(header[i], c) for i, c in enumerate(cells)))
        csv_path.write_text('\n'.join(out) + '\n')
    return csv_path


def set_unit(column: str, unit: str):
    def edit(side):
        for c in side['columns']:
            if c['name'] == column:
                c['unit'] = unit
    return edit
