"""benchmarks/stock_must_show.py: the one-page table of issue 13 must-show 1 says NOT MET for a check that is not
met, and refuses a diagnostic closed-loop run or a missing result in one line."""
import copy
import json

from project_data import load_benchmark


def test_a_check_not_met_is_marked_and_clears_the_all_met_flag():
    mod = load_benchmark('stock_must_show')
    open_doc = json.loads(mod.OPEN.read_text())
    closed_doc = json.loads(mod.CLOSED.read_text())
    bad = copy.deepcopy(closed_doc)
    c = bad['recordings']['M03']['checks']['speed_at_0.41_mps']
    c.update(diff=0.0254, met=False)
    lines, all_met, _, _ = mod.rows(open_doc, bad)
    assert not all_met
    (row,) = [line for line in lines if 'speed at 0.41 m' in line]
    cells = row.strip('|').split('|')[1:]
    assert '+0.0254 m/s **NOT MET**' in cells[2] and all('NOT MET' not in x for i, x in enumerate(cells) if i != 2)
    bad_open = copy.deepcopy(open_doc)
    bad_open['splits']['A']['recordings']['M02']['hold']['rms_v'] = 0.06
    assert not mod.rows(bad_open, closed_doc)[1]


def test_a_diagnostic_or_missing_result_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    mod = load_benchmark('stock_must_show')
    doc = json.loads(mod.CLOSED.read_text())
    diag = tmp_path / 'closed_loop.json'
    diag.write_text(json.dumps({**doc, 'diagnostic': 'differential changeover tau 0.06 s'}))
    monkeypatch.setattr(mod, 'CLOSED', diag)
    assert mod.main(['--out', str(tmp_path / 'x.md')]) == 2
    err = capsys.readouterr().err.strip()
    assert 'diagnostic' in err and '\n' not in err
    monkeypatch.setattr(mod, 'CLOSED', tmp_path / 'absent.json')
    assert mod.main(['--out', str(tmp_path / 'x.md')]) == 2
    err = capsys.readouterr().err.strip()
    assert 'absent.json' in err and '\n' not in err
    assert not (tmp_path / 'x.md').exists()
