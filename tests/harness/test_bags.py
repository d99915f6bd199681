"""Bags: MCAP recording, reading in a fresh process, crash recovery, comparison, CSV export."""
import csv
import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from clamp_harness import bags
from clamp_harness.errors import BagExistsError, BagFormatError
from clamp_harness.topic_table import TopicSpec

TOPICS = [TopicSpec('/plant/analog', 'std_msgs/msg/Float64MultiArray'),
          TopicSpec('/plant/state', 'sensor_msgs/msg/JointState')]
LABELS = ['tick', 'crosshead_position_m']


def _record(path, ticks, scale=1.0):
    with bags.BagRecorder(path, topics=TOPICS, run_config={'scenario': 'closing'},
                          machine={'name': 's12000'}) as rec:
        for k in range(ticks):
            rec.write_array('/plant/analog', k * 1_000_000, [k, scale * np.sin(k / 10)], LABELS)


def test_bag_written_is_read_by_a_fresh_process(tmp_path):
    bag = tmp_path / 'run1'
    _record(bag, 250)
    script = textwrap.dedent(f'''
        import json
        from pathlib import Path
        import yaml
        from rosbags.highlevel import AnyReader
        bag = Path({str(bag)!r})
        with AnyReader([bag]) as r:
            counts = {{c.topic: c.msgcount for c in r.connections}}
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        storage, custom = meta['storage_identifier'], meta['custom_data']
        print(json.dumps({{'counts': counts, 'storage': storage, 'custom': custom}}))
    ''')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, check=True)
    info = json.loads(out.stdout)
    assert info['storage'] == 'mcap'
    assert info['counts'] == {'/run/config': 1, '/plant/analog': 250, '/plant/state': 0}
    assert json.loads(info['custom']['clamp.run_config']) == {'scenario': 'closing'}
    config = bags.run_config(bag)
    assert config == {'run': {'scenario': 'closing'}, 'machine': {'name': 's12000'}}
    data = bags.read_bag(bag)
    stamps, msgs = data['/plant/analog']
    assert stamps.tolist() == [k * 1_000_000 for k in range(250)]
    assert msgs[17].data[1] == pytest.approx(np.sin(1.7))
    assert data['/run/config'][0].tolist() == [0]


def test_existing_bag_directory_is_refused_and_untouched(tmp_path):
    bag = tmp_path / 'exists'
    bag.mkdir()
    with pytest.raises(BagExistsError, match='exists already'):
        _record(bag, 3)
    assert list(bag.iterdir()) == []


def test_reindex_recovers_complete_chunks_after_sigkill(tmp_path):
    bag = tmp_path / 'killed'
    # 2.35 s of data at 1 kHz with 0.1 s chunks: 23 complete chunks of messages, the 24th open
    script = textwrap.dedent(f'''
        import os, signal
        from clamp_harness.bags import BagRecorder
        from clamp_harness.topic_table import TopicSpec
        rec = BagRecorder({str(bag)!r}, topics=[TopicSpec('/plant/analog', 'std_msgs/msg/Float64MultiArray')])
        rec.open()
        for k in range(2350):
            rec.write_array('/plant/analog', k * 1_000_000, [k, 0.5 * k], ['tick', 'x_m'])
        os.kill(os.getpid(), signal.SIGKILL)
    ''')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True)
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(BagFormatError, match='reindex'):
        bags.read_bag(bag)
    scan = bags.scan_mcap(next(bag.glob('*.mcap')))
    assert not scan.complete
    result = bags.reindex(bag)
    assert result['topics']['/plant/analog'] == 2300
    assert result['messages'] == 2301           # + /run/config
    stamps, msgs = bags.read_bag(bag)['/plant/analog']
    assert stamps.tolist() == [k * 1_000_000 for k in range(2300)]
    assert [m.data[1] for m in msgs[-2:]] == [0.5 * 2298, 0.5 * 2299]
    assert (bag / 'metadata.yaml').exists()


def test_reindex_of_truncated_file_keeps_chunks_before_the_cut(tmp_path):
    bag = tmp_path / 'cut'
    _record(bag, 1000)
    mcap = next(bag.glob('*.mcap'))
    full = bags.scan_mcap(mcap)
    raw = mcap.read_bytes()
    mcap.write_bytes(raw[:len(raw) // 2])       # cut in the middle of a chunk
    (bag / 'metadata.yaml').unlink()
    result = bags.reindex(bag)
    kept = result['topics']['/plant/analog']
    assert 0 < kept < 1000 and kept % 100 == 0  # whole 0.1 s chunks only
    assert len(full.messages) == 1001


def test_compare_identical_and_different(tmp_path):
    _record(tmp_path / 'a', 300)
    _record(tmp_path / 'b', 300)
    _record(tmp_path / 'c', 300, scale=1.001)
    _record(tmp_path / 'd', 299)
    same = bags.compare_bags(tmp_path / 'a', tmp_path / 'b')
    assert same['identical'] is True
    assert same['signals']['/plant/analog/crosshead_position_m']['max_abs'] == 0.0
    diff = bags.compare_bags(tmp_path / 'a', tmp_path / 'c')
    assert diff['identical'] is False
    sig = diff['signals']['/plant/analog/crosshead_position_m']
    expected = 0.001 * np.abs(np.sin(np.arange(300) / 10))
    assert sig['max_abs'] == pytest.approx(expected.max(), rel=1e-9)
    assert sig['rms'] == pytest.approx(np.sqrt(np.mean(expected**2)), rel=1e-9)
    assert diff['signals']['/plant/analog/tick']['max_abs'] == 0.0
    shorter = bags.compare_bags(tmp_path / 'a', tmp_path / 'd')
    assert shorter['identical'] is False
    assert shorter['missing_samples'] == {'/plant/analog': 1}


def test_export_csv_one_file_per_topic(tmp_path):
    _record(tmp_path / 'e', 20)
    files = bags.export_csv(tmp_path / 'e', tmp_path / 'csv')
    names = sorted(os.path.basename(f) for f in files)
    assert names == ['plant__analog.csv', 'plant__state.csv', 'run__config.csv']
    with open(tmp_path / 'csv' / 'plant__analog.csv') as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ['t_s', 'stamp_ns', 'tick', 'crosshead_position_m']
    assert len(rows) == 21
    assert float(rows[6][3]) == np.sin(0.5)
    assert rows[6][1] == '5000000' and rows[6][2] == '5'          # integers as integers
    assert float(rows[6][0]) == 0.005
