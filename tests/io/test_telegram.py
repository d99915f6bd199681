"""Telegrams: pack/unpack, exact sequence accounting, the fault-injecting link."""
import numpy as np
import pytest

from clamp_io.errors import TelegramError
from clamp_io.telegram import (MAX_EXACT_INT, Arrival, SequenceMonitor, Telegram, TelegramLink, pack,
                               unpack)


def test_pack_unpack_roundtrip_exact():
    for seq, tick in [(0, 0), (1, 7), (123456789, 123456790), (MAX_EXACT_INT - 1, MAX_EXACT_INT)]:
        t = Telegram(seq, tick, (1.5, -2.25e6, float('nan'), 1e-300))
        data = pack(t)
        assert all(isinstance(v, float) for v in data)
        back = unpack(np.array(data, dtype=np.float64))   # as Float64MultiArray.data would hold it
        assert back.seq == seq and back.tick == tick
        assert back.values[:2] == t.values[:2] and back.values[3] == t.values[3]
        assert np.isnan(back.values[2])


def test_unpack_errors():
    with pytest.raises(TelegramError, match='seq, tick'):
        unpack([1.0])
    with pytest.raises(TelegramError, match='seq'):
        unpack([1.5, 2.0])
    with pytest.raises(TelegramError, match='tick'):
        unpack([1.0, float('nan')])
    with pytest.raises(TelegramError, match='seq'):
        unpack([-1.0, 0.0])
    with pytest.raises(TelegramError, match='seq'):
        unpack([2.0 ** 54, 0.0])
    with pytest.raises(TelegramError, match='expected at least 2'):
        unpack([3.0, 3.0, 1.0], n_values=2)


def test_monitor_exact_losses_with_seeded_loss_pattern():
    rng = np.random.default_rng(20240601)
    n = 5000
    kept = rng.random(n) >= 0.07          # 7 % loss, pattern drawn here, independent of the code
    kept[0] = True
    mon = SequenceMonitor()
    for seq in np.flatnonzero(kept):
        assert mon.receive(int(seq)) is Arrival.IN_ORDER
    last = np.flatnonzero(kept).max()
    assert mon.lost == int(np.sum(~kept[:last + 1]))    # trailing losses are not yet visible
    assert mon.received == mon.in_order == int(kept.sum())
    assert mon.late == 0 and mon.duplicate == 0


def test_monitor_late_and_duplicate():
    mon = SequenceMonitor()
    kinds = [mon.receive(s) for s in [0, 1, 4, 2, 2, 5, 4, 3, 0, 9]]
    assert kinds == [Arrival.IN_ORDER, Arrival.IN_ORDER, Arrival.IN_ORDER, Arrival.LATE, Arrival.DUPLICATE,
                     Arrival.IN_ORDER, Arrival.DUPLICATE, Arrival.LATE, Arrival.DUPLICATE, Arrival.IN_ORDER]
    # distinct received: 0,1,2,3,4,5,9 -> lost = 6,7,8
    assert mon.counts() == {'received': 10, 'in_order': 5, 'lost': 3, 'late': 2, 'duplicate': 3}
    assert mon.receive(7) is Arrival.LATE and mon.lost == 2


def test_monitor_with_expected_start():
    mon = SequenceMonitor(next_expected=10)
    mon.receive(13)
    assert mon.lost == 3
    assert mon.receive(5) is Arrival.LATE        # before the start: never counted lost
    assert mon.receive(5) is Arrival.DUPLICATE
    assert mon.lost == 3 and mon.late == 1


def test_link_shuffled_stream_invariants():
    rng = np.random.default_rng(7)
    link = TelegramLink(loss_fraction=0.2, max_jitter_periods=3, rng=rng)
    mon = SequenceMonitor(next_expected=0)
    delays = []
    for k in range(3000):
        link.send(k, Telegram(k, k))
        for t in link.deliver(k):
            delays.append(k - t.tick)
            mon.receive(t.seq)
    for k in range(3000, 3010):   # flush
        for t in link.deliver(k):
            mon.receive(t.seq)
    assert link.in_flight == 0
    assert min(delays) == 0 and max(delays) == 3
    assert mon.received == 3000 - link.dropped
    assert mon.duplicate == 0
    # every telegram is either received or lost; the last one may be lost unseen
    assert mon.in_order + mon.late + mon.lost == mon.next_expected
    assert 0.17 < link.dropped / 3000 < 0.23


def test_link_needs_rng_and_valid_args():
    with pytest.raises(TelegramError, match='rng'):
        TelegramLink(0.1, 0, None)
    with pytest.raises(TelegramError, match='loss_fraction'):
        TelegramLink(1.0, 0, np.random.default_rng(0))
    with pytest.raises(TelegramError, match='max_jitter_periods'):
        TelegramLink(0.0, -1, np.random.default_rng(0))
    plain = TelegramLink()
    plain.send(3, Telegram(3, 3))
    assert [t.seq for t in plain.deliver(3)] == [3]
