"""`clamp validate` entry the harness CLI can dispatch to: main(argv) -> exit code (0 ok, 2 bad input)."""
from __future__ import annotations

import argparse
import json
import shlex
import sys

from .errors import AnalysisError
from .validate import print_to_stderr, run_validation


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(prog='clamp validate', description='residual -> effect -> add -> refit loop')
    ap.add_argument('recordings', nargs='+')
    ap.add_argument('--holdout', nargs='*', default=[])
    ap.add_argument('--report', default=None)
    ap.add_argument('--model-out', default=None)
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    try:
        s = run_validation(a.recordings, a.holdout, report_dir=a.report, model_out=a.model_out,
                           command='clamp validate ' + ' '.join(shlex.quote(x) for x in argv))
    except AnalysisError as exc:
        print(f'clamp validate: {exc}', file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(s))
    else:
        print(f"mechanics RMS force residual {s['baseline']['rms_force_residual_n']:.4g} -> "
              f"{s['final']['rms_force_residual_n']:.4g} N")
        for e in s['effects_added']:
            print(f"  + {e['name']} [{e['category']}] {e['parameters']}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
