#!/usr/bin/env python3
"""Write docs/topics.md and docs/parameters.md from the packages' tables (the single sources)."""
from pathlib import Path

from clamp_controller.params import PARAMS as CONTROLLER
from clamp_io import topics
from clamp_io.lifecycle import LIFECYCLE_PARAMS
from clamp_io.params import RACK_PARAMS
from clamp_plant.params import PLANT_PARAMS
from clamp_reference.params import PARAM_TABLE as REFERENCE

ROOT = Path(__file__).resolve().parents[1]


def topics_md() -> str:
    lines = ['# Topics (generated from `clamp_io.topics` by scripts/gen_docs.py)', '',
             '| topic | type | QoS | rate | publisher | subscribers | fields / units |', '|---|---|---|---|---|---|---|']
    for t in topics.TOPICS:
        rate = f'{t.rate_hz:g} Hz' if t.rate_hz else 'event'
        fields = ', '.join(f'`{f}`' for f in t.fields)
        lines.append(f'| `{t.name}` | `{t.msg_type}` | {t.qos} | {rate} | {t.publisher} | '
                     f'{", ".join(t.subscribers)} | {fields}: {t.description} |')
    lines += ['', 'QoS profiles: ' + '; '.join(f'**{k}** = {v.reliability}, {v.durability}, depth {v.depth}'
                                              for k, v in topics.QOS_PROFILES.items()), '',
              'The `clamp_interfaces` messages are generated from this table (`scripts/gen_interfaces.py` writes '
              '`src/clamp_interfaces/msg/`; `ros2 interface show clamp_interfaces/msg/<Name>` prints one): a '
              '`std_msgs/Header` (stamp t_k = tick * 1 ms, simulated time), then the fields above in this order, '
              'each float64 (seq and tick too, exact to 2^53, so that a corrupted or non-finite value reaches the '
              'receiver\'s checks); `/diagnostics/timing` then has `float64[] tick_lateness_s`; the event message '
              'has `int64 tick`, `string source, event, detail` (detail: a JSON object). The nodes send them '
              'serialized (`clamp_io.cdr.RowCodec`), `ros2 topic echo` and bags show every field by name.', '']
    return '\n'.join(lines)


def params_md() -> str:
    lines = ['# Parameters (generated from the packages\' parameter tables by scripts/gen_docs.py)', '']
    for node, table in (('plant', PLANT_PARAMS), ('io_rack', RACK_PARAMS), ('reference', REFERENCE),
                        ('controller', CONTROLLER), ('every node (clamp_io.lifecycle: after the scenario, real-time set-up)',
                                                     LIFECYCLE_PARAMS)):
        lines += [f'## `{node}`' if ' ' not in node else f'## {node}', '', '| name | type | default | unit | range | description |',
                  '|---|---|---|---|---|---|']
        for p in table:
            lines.append(f'| `{p.name}` | {p.type.__name__} | `{p.default!r}` | {p.unit} | {p.range_text} | '
                         f'{p.description} |')
        lines.append('')
    return '\n'.join(lines)


if __name__ == '__main__':
    (ROOT / 'docs' / 'topics.md').write_text(topics_md())
    (ROOT / 'docs' / 'parameters.md').write_text(params_md())
    print('wrote docs/topics.md, docs/parameters.md')
