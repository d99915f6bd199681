#!/usr/bin/env python3
"""Write a params file that runs a recording's machine set-up with the replica of its stock controller.

    .venv/bin/python scripts/stock_params.py data/measurements/M01.json --out stock_M01.yaml
                                             [--fitted-model reports/validation/split_B/fitted_model.json]

The file (ROS 2 params layout, every node's section) holds: controller `control_law: sidecar_stock` and the
sidecar's stock-controller values (clamp_controller.stock.sidecar_values), reference = the sidecar's profile
(clamp_reference.params.from_sidecar_profile) with the hold at the controller's request (the replica's lock lead
trigger, hold_by_controller), plant = hydraulic actuator, the recording's mold mass and clamp
setting, and the fitted model if given. Then: `clamp simulate cycle --params stock_M01.yaml` (or `clamp launch`).
Bad input (no such file, a sidecar the replica does not implement): one line on stderr, exit 2.
"""
import argparse
import json
import sys
from pathlib import Path

import yaml

from clamp_controller.errors import ControllerParamError
from clamp_controller.stock import sidecar_values
from clamp_reference.params import from_sidecar_profile


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('sidecar', type=Path)
    ap.add_argument('--out', type=Path, required=True)
    ap.add_argument('--fitted-model', type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        sc = json.loads(args.sidecar.read_text())
        controller = sidecar_values(sc)
        plant = {'actuator': 'hydraulic', 'mold_mass_kg': float(sc['mold_mass_kg']),
                 'clamp_percent': float(sc['clamp_percent'])}
    except (OSError, ValueError, KeyError, ControllerParamError) as exc:
        print(f'stock_params: {args.sidecar}: {exc}'.splitlines()[0], file=sys.stderr)
        return 2
    if args.fitted_model is not None:
        if not args.fitted_model.is_file():
            print(f'stock_params: fitted model {str(args.fitted_model)!r} not found', file=sys.stderr)
            return 2
        plant['fitted_model'] = str(args.fitted_model)
    doc = {'plant': {'ros__parameters': plant},
           'reference': {'ros__parameters': from_sidecar_profile(sc.get('profile', {}), hold_by_controller=True)},
           'controller': {'ros__parameters': controller}}
    args.out.write_text(yaml.safe_dump(doc, sort_keys=False))
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
