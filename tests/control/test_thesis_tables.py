"""Erratum Table 4-3 (docs/errata.md): the profit the thesis prints in Tables 4-2 and 4-4 is the
reduction against the first row, (t0 - t) / t0; on its own durations Table 4-3's is 314.9 ms / 10.92 %, not the
printed 311 ms / 10.79 %. The report's profit is that definition (benchmarks/thesis_report.py)."""
import importlib.util
from pathlib import Path

import pytest


@pytest.fixture(scope='module')
def report():
    path = Path(__file__).resolve().parents[2] / 'benchmarks' / 'thesis_report.py'
    spec = importlib.util.spec_from_file_location('thesis_report', path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize('base_s, x_s, printed_ms, printed_pct', [
    (2.58868, 2.54274, 45.9, 1.7), (2.58868, 2.33681, 252.0, 9.7),       # Table 4-2
    (2.365, 2.3175, 47.0, 2.0), (2.365, 2.1669, 198.0, 8.3)])             # Table 4-4
def test_tables_4_2_and_4_4_use_the_reduction_against_the_first_row(report, base_s, x_s, printed_ms, printed_pct):
    ms, pct = report.profit(base_s, x_s)
    assert ms == pytest.approx(printed_ms, abs=1.0)
    assert pct == pytest.approx(printed_pct, abs=0.1)


def test_table_4_3_profit_is_misprinted(report):
    ms, pct = report.profit(*report.THESIS_T43)
    assert ms == pytest.approx(314.9, abs=0.05)
    assert pct == pytest.approx(10.92, abs=0.005)
    assert abs(ms - 311.0) > 3.0 and abs(pct - 10.79) > 0.1


def test_feed_forward_is_what_makes_the_opening_follow_the_reference(report, monkeypatch):
    """Erratum 11 (section 4.8.2 says "feed back" for Fig 4-30): in the thesis mode of the controller the
    opening follows the reference because of the feed-forward, not the feedback (segment gains of the parameter
    table; the report's cached criterion gains are not read or written here)."""
    from clamp_harness.loop import run_in_process
    monkeypatch.setattr(report, 'table_gains', dict)
    rms = {}
    for ff in (False, True):
        result = run_in_process('opening', report.options('opening', 'thesis', ff, report.OPEN_FROM_M,
                                                          report.OPEN_TO_M))
        rms[ff] = report.summary_row(result, None)['rms_velocity_error_mps']
    assert rms[True] < 0.7 * rms[False]


def test_thesis_mode_feedback_only_closing_ends_at_the_lock_inside_the_plant_range(report, monkeypatch):
    """Issue 19: the thesis-mode PID-only row of Table 4-2 (no feed-forward, no clamp-load term) with the report's
    gains (the loop criterion's Kp in every segment, computed here, the report's cache neither read nor written)
    must not push the crosshead through the lock out of the plant's range after the timed end (with the table's
    clamping Kp it left at -15 mm): it ends at the lock position, within 1 mm, and never below the stretched end
    q = 0."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.summary import run_trace
    monkeypatch.setattr(report, 'cached', lambda key, fn: fn())
    result = run_in_process('closing', report.options('closing', 'thesis', False, report.CLOSE_FROM_M))
    assert result.failure is None
    tr = run_trace(result)
    q_lock = result.values['reference']['q_lock']
    assert abs(tr.q_m[-1] - q_lock) < 1e-3
    assert tr.q_m.min() > 0.0


def test_readme_linkage_statement_is_the_generated_one(report):
    """Must-show 7: README's rigid-linkage statement is the block thesis_report.py writes from its measured numbers
    (reports/thesis/cache/linkage.json), not a hand copy."""
    import json
    text = (report.ROOT / 'README.md').read_text()
    i, j = text.index(report.README_BEGIN), text.index(report.README_END)
    numbers = json.loads((report.CACHE / 'linkage.json').read_text())
    assert text[i + len(report.README_BEGIN):j].strip() == report.readme_linkage_text(numbers)


def test_table_4_1_run_3_runs_only_with_the_override_and_shows_its_zone_violation(report, monkeypatch):
    """Table 4-1 run 3 ("deceleration started too late", a limit violated): points later than the zone rules allow
    are refused by default, and with the explicit override allow_zone_violation = 1 the closing runs and the run
    summary reports a zone violation (judged on the true crosshead speed against the zone limits). Stock criterion
    gains replaced by the parameter table's (the report's cache neither read nor written)."""
    from clamp_harness.loop import run_in_process
    from clamp_harness.summary import run_summary
    monkeypatch.setattr(report, 'table_gains', dict)
    late = {'q_dec1': 0.5945 - 0.06, 'q_dec2': 0.4257 - 0.06}      # the C2C-tuned points (30 / 24 mm) 60 mm later
    with pytest.raises(ValueError, match='q_dec|t_dec'):
        run_in_process('closing', report.options('closing', 'thesis', True, report.F416_FROM_M, reference=late))
    result = run_in_process('closing', report.options('closing', 'thesis', True, report.F416_FROM_M,
                                                      reference={**late, 'allow_zone_violation': 1.0}))
    kinds = {v['kind'] for v in run_summary(result, end_position_m=report.F416_TO_M)['limit_violations']}
    assert kinds & {'mold_protection', 'die_kiss'}, kinds
