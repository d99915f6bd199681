#!/usr/bin/env python3
"""Write src/clamp_interfaces/ (msg/*.msg, CMakeLists.txt) from the topic table clamp_io.topics (the single
source of every field name), then the bag writer's schema table (clamp_harness/data/bag_schemas.json: the
definitions and hashes of every recorded message type, from rosbags' store with those messages registered);
tests/packaging/test_interfaces_current.py and tests/harness/test_bag_fast_write.py check both are current."""
import json
from pathlib import Path

from clamp_io import messages, topics

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'src' / topics.INTERFACES_PACKAGE


def generated() -> dict[Path, str]:
    """{path: text} of every generated file."""
    out = {PACKAGE / 'msg' / f'{messages.message_name(t)}.msg': messages.definition(t)
           for t in topics.INTERFACE_TOPICS}
    out[PACKAGE / 'CMakeLists.txt'] = messages.cmake_lists()
    return out


def stale() -> list[str]:
    """Generated files that differ from what the table makes, and .msg files the table does not make."""
    files = generated()
    out = [str(p.relative_to(ROOT)) for p, text in files.items() if not p.exists() or p.read_text() != text]
    out += [str(p.relative_to(ROOT)) for p in sorted((PACKAGE / 'msg').glob('*.msg')) if p not in files]
    return out


if __name__ == '__main__':
    files = generated()
    (PACKAGE / 'msg').mkdir(parents=True, exist_ok=True)
    for p in (PACKAGE / 'msg').glob('*.msg'):
        if p not in files:
            p.unlink()
    for p, text in files.items():
        p.write_text(text)
    print(f'wrote {len(files)} files in {PACKAGE.relative_to(ROOT)}')
    from clamp_harness import bags  # noqa: PLC0415 (the harness's table, made after the messages it describes)
    bags.typestore.cache_clear()
    bags.SCHEMA_TABLE.write_text(json.dumps(bags.schema_table_of(bags.typestore()), indent=1) + '\n')
    print(f'wrote {bags.SCHEMA_TABLE.relative_to(ROOT)}')
