"""Timing figures from known lateness / round-trip samples."""
import numpy as np
import pytest

from clamp_harness.timing import TimingRow, lockstep_timing, realtime_timing


def test_realtime_late_and_missed_ticks_from_rack_rows():
    """The rack's rows list each tick's lateness; skipped ticks count as late (missed deadlines)."""
    from clamp_io.timing import StepTimer
    from clamp_harness.fields import array_labels
    from clamp_io import topics
    rack = StepTimer('io_rack', every=4, keep_lateness=True)
    plant = StepTimer('plant', every=4)
    lateness = {0: 0.1e-3, 1: 0.6e-3, 2: 0.2e-3, 4: 0.9e-3, 5: 0.0, 6: 0.1e-3, 7: 0.2e-3, 8: 0.3e-3}  # tick 3 missed
    rows = []
    for k, late in lateness.items():
        for timer, step in ((rack, 0.1e-3), (plant, 0.7e-3 if k == 5 else 0.2e-3)):
            data = timer.record(k, 0.0, step, late)
            if data is not None:
                labels = list(topics.TIMING_FIELDS) + [f'data_{i}' for i in range(len(topics.TIMING_FIELDS), len(data))]
                assert array_labels(type('M', (), {'data': data, 'layout': type('L', (), {'dim': []})()})(),
                                    topics.TIMING_FIELDS) == labels
                rows.append(TimingRow.from_data(data, labels))
    out = realtime_timing(rows, ticks=9, wall_s=0.009)
    assert out['missed_ticks'] == 1
    assert out['late_ticks'] == 3            # ticks 1 and 4 late, tick 3 missed
    assert out['compute']['plant']['steps_over_500us'] == 1
    assert out['realtime_factor'] == pytest.approx(1.0)
    samples = np.array([lateness[k] for k in sorted(lateness)])
    dev = np.abs(samples - np.median(samples))
    assert out['p99_jitter_ms'] == pytest.approx(np.percentile(dev, 99) * 1e3)


def test_lockstep_round_trips():
    trips = [1e-3] * 98 + [2e-3, 3e-3]
    out = lockstep_timing(trips, wall_s=0.5)
    assert out['ticks'] == 100 and out['late_ticks'] == 2
    assert out['ticks_per_s'] == pytest.approx(200.0)
    assert out['realtime_factor'] == pytest.approx(0.2)


def test_cpu_latency_request_is_held_only_inside_the_block():
    """The real-time run's PM QoS request: the loop CPU's resume latency reads 'n/a' (idle polls) while held
    (when permitted), and the previous value is back once the block ends."""
    from pathlib import Path
    from clamp_harness.launcher import LOOP_CPU, cpu_latency_request
    path = Path(f'/sys/devices/system/cpu/cpu{LOOP_CPU}/power/pm_qos_resume_latency_us')
    before = path.read_text().strip() if path.exists() else None
    with cpu_latency_request() as held:
        assert isinstance(held, bool)
        if held:
            assert path.read_text().strip() == 'n/a'
    if before is not None:
        assert path.read_text().strip() == before
    with cpu_latency_request(False) as held:
        assert held is False


def test_a_tick_run_without_the_command_of_the_tick_before_is_late_end_to_end_and_counted_once():
    """Issue 18's late tick: the rack woke > 0.5 ms late, skipped the tick, or ran tick k without U_{k-1}. A tick
    both woken late and without its command is one late tick; the CPU time of the steps goes with the row."""
    from clamp_io import topics
    from clamp_io.timing import StepTimer
    rack = StepTimer('io_rack', every=5, keep_lateness=True)
    # tick: (lateness, ran without U_{k-1}); tick 2 without its command, tick 3 late AND without it
    ticks = {0: (0.1e-3, False), 1: (0.1e-3, False), 2: (0.1e-3, True), 3: (0.7e-3, True), 4: (0.1e-3, False)}
    data = None
    for k, (late, no_command) in ticks.items():
        data = rack.record(k, 0.0, 0.2e-3, late, no_command, cpu_s=0.05e-3 * (k + 1))
    labels = list(topics.TIMING_FIELDS) + [f'data_{i}' for i in range(len(topics.TIMING_FIELDS), len(data))]
    row = TimingRow.from_data(data, labels)
    assert row.command_late == 1 and row.worst_cpu_step_s == pytest.approx(0.25e-3)
    assert row.lateness_s == tuple(late for late, _ in ticks.values())
    out = realtime_timing([row], ticks=5, wall_s=0.005)
    assert (out['late_ticks'], out['woke_late_ticks'], out['command_late_ticks']) == (2, 1, 1)
