"""Output of the `clamp` command: exactly one JSON object on stdout (--json) or a human summary.

Progress and errors go to stderr. Non-finite floats become null (strict JSON), numpy values plain ones.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping, TextIO

import numpy as np


def plain(value: Any) -> Any:
    """A JSON-able copy: numpy -> python, non-finite floats -> None, paths -> str, tuples -> lists."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, '__dataclass_fields__'):
        return {k: plain(getattr(value, k)) for k in value.__dataclass_fields__}
    return value


def _human(value: Any, indent: int = 0) -> list[str]:
    pad = '  ' * indent
    lines: list[str] = []
    if isinstance(value, Mapping):
        for key, item in value.items():
            if isinstance(item, (Mapping, list)) and item:
                lines.append(f'{pad}{key}:')
                lines.extend(_human(item, indent + 1))
            else:
                lines.append(f'{pad}{key}: {_scalar(item)}')
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, Mapping):
                sub = _human(item, indent + 1)
                lines.append(f'{pad}- ' + sub[0].strip() if sub else f'{pad}-')
                lines.extend(sub[1:])
            else:
                lines.append(f'{pad}- {_scalar(item)}')
    else:
        lines.append(f'{pad}{_scalar(value)}')
    return lines


def _scalar(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    if value == [] or value == {}:
        return 'none'
    return str(value)


def emit(result: Mapping[str, Any], as_json: bool, out: TextIO | None = None) -> None:
    """Print the result: one JSON object (as_json) or an indented human summary."""
    out = sys.stdout if out is None else out
    data = plain(result)
    if as_json:
        out.write(json.dumps(data, sort_keys=False, allow_nan=False) + '\n')
    else:
        out.write('\n'.join(_human(data)) + '\n')
    out.flush()


def dumps_indented(result: Mapping[str, Any]) -> str:
    """The result as indented strict JSON (a file's content)."""
    return json.dumps(plain(result), indent=2, allow_nan=False) + '\n'


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def error(prog: str, text: str) -> None:
    """The ONE clear message on stderr of a failed or refused command."""
    first = str(text).strip() or 'unknown error'
    print(f'{prog}: error: {first}', file=sys.stderr, flush=True)
