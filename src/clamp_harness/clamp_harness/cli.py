"""The `clamp` umbrella command (docs/cli-contract: ../shared/cli-contract.md).

Exit codes: 0 ok, 1 the run failed (a node died or timed out, a limit was violated, the safety chain stopped the
machine: `safety_stops`), 2 bad input with ONE clear message on stderr. With --json exactly one JSON object goes
to stdout; progress to stderr.
Every subcommand imports its owning module lazily, so a missing module gives a clear error instead of
breaking the whole command.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from . import jsonout
from .errors import ConfigError, HarnessError, Interrupted, RunFailed

PROG = 'clamp'
SCENARIOS = ('closing', 'opening', 'cycle')
ESTIMATORS = ('stork', 'svf1', 'svf2')
from clamp_plant.params import ACTUATORS   # noqa: E402  (the one table of actuators)


class _Parser(argparse.ArgumentParser):
    """argparse with ONE error line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        jsonout.error(self.prog, message)
        raise SystemExit(2)


class _ModuleMissing(HarnessError):
    pass


def _load(module: str, what: str):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise _ModuleMissing(f'{what} is not available: cannot import {module} ({exc})') from exc


def _positive(kind: type, name: str, allow_zero: bool = False) -> Callable[[str], Any]:
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{name} must be a number, got {text!r}') from None
        if value < 0 or (value == 0 and not allow_zero):
            raise argparse.ArgumentTypeError(f'{name} must be {">= 0" if allow_zero else "> 0"}, got {text}')
        return value
    return parse


def _run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('scenario', choices=SCENARIOS, help='closing, opening or cycle')
    # an option not given leaves the params file's value, else the parameter table's default (noted in brackets)
    parser.add_argument('--mold-mass', type=_positive(float, '--mold-mass', True), default=None,
                        metavar='KG', help='mold mass on the moving platen [kg] (0)')
    parser.add_argument('--clamp-percent', type=_positive(float, '--clamp-percent'), default=None,
                        metavar='P', help='clamp force in percent of nominal (100)')
    parser.add_argument('--ff', dest='ff', action=argparse.BooleanOptionalAction, default=None,
                        help='velocity feed-forward from the reduced model (on)')
    parser.add_argument('--adc-bits', type=_positive(int, '--adc-bits'), default=None, metavar='N', help='(12)')
    parser.add_argument('--velocity-estimator', choices=ESTIMATORS, default=None, help='(stork)')
    parser.add_argument('--svf-hz', type=_positive(float, '--svf-hz'), default=None, metavar='F', help='(50)')
    parser.add_argument('--params', type=Path, default=None, metavar='FILE.yaml',
                        help='ROS 2 parameter file (node: ros__parameters: {...})')
    parser.add_argument('--actuator', choices=ACTUATORS, default=None,
                        help='the plant\'s actuator and the controller built for it: thesis (force source, the thesis '
                             'controller) or hydraulic (flow valve, the flow-valve controller) (thesis)')
    parser.add_argument('--bag', type=Path, default=None, metavar='DIR',
                        help='record the run there (default bags/<scenario>-<timestamp>)')


def _json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--json', action='store_true', help='print one JSON object on stdout')


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description='Digital twin of the clamp of a 12000 kN toggle-clamp machine')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser, metavar='SUBCOMMAND')

    p = sub.add_parser('kinematics', help='knee-lever table from the machine spec')
    p.add_argument('--at', type=float, nargs='+', metavar='X', help='crosshead positions [m]')
    _json_flag(p)

    p = sub.add_parser('simulate', help='one run, all cores in one process')
    _run_options(p)
    _json_flag(p)

    p = sub.add_parser('launch', help='the same run as a ROS 2 graph, one process per node')
    _run_options(p)
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    p.add_argument('--max-duration', type=_positive(float, '--max-duration'), default=15.0, metavar='S',
                   help='end the run after this much simulated time [s]')
    p.add_argument('--tick-timeout', type=_positive(float, '--tick-timeout'), default=1.0, metavar='S')
    p.add_argument('--kill', action='append', default=[], metavar='NODE:T[:SIGNAL]',
                   help='fault injection: send SIGKILL (or SIGINT/SIGTERM) to NODE at T s (repeatable)')
    p.add_argument('--no-cpu-latency', dest='cpu_latency', action='store_false',
                   help='real time: do not hold /dev/cpu_dma_latency at 0 during the run')
    p.add_argument('--kill-linger', type=_positive(float, '--kill-linger', True), default=0.0, metavar='S',
                   help='keep recording this long after an injected kill before the run fails')
    _json_flag(p)

    p = sub.add_parser('play', help='republish a bag on its recorded timeline, recording the result')
    p.add_argument('bag', type=Path, metavar='BAG')
    p.add_argument('--topics', nargs='+', metavar='T', help='topics to republish (default /io/valve)')
    p.add_argument('--record', type=Path, metavar='BAG_OUT', help='record into (default BAG-play)')
    p.add_argument('--into', choices=('plant', 'graph'), default='plant',
                   help='plant: start the plant node alone; graph: a graph running in ROS_DOMAIN_ID')
    p.add_argument('--fitted-model', type=Path, metavar='FILE',
                   help='--into plant: the plant runs this fitted model (clamp validate) instead of the thesis model')
    _json_flag(p)

    p = sub.add_parser('export', help='every topic of a bag as CSV')
    p.add_argument('bag', type=Path, metavar='BAG')
    p.add_argument('--csv', type=Path, required=True, metavar='DIR')
    _json_flag(p)

    p = sub.add_parser('reindex', help='rebuild the metadata of a bag whose recorder died')
    p.add_argument('bag', type=Path, metavar='BAG')
    _json_flag(p)

    p = sub.add_parser('compare', help='bag playback comparison')
    p.add_argument('bag_a', type=Path, metavar='BAG_A')
    p.add_argument('bag_b', type=Path, metavar='BAG_B')
    p.add_argument('--include-all', action='store_true',
                   help='also compare /run/config and /diagnostics/timing (wall-clock dependent)')
    _json_flag(p)

    p = sub.add_parser('import', help='measurement (CSV + JSON sidecar) to a bag')
    p.add_argument('file', type=Path, metavar='FILE.csv')
    p.add_argument('--out', type=Path, required=True, metavar='BAG')
    _json_flag(p)

    p = sub.add_parser('validate', help='residual -> effect -> add -> refit loop')
    p.add_argument('recordings', type=Path, nargs='+', metavar='REC')
    p.add_argument('--holdout', type=Path, nargs='+', default=[], metavar='REC')
    p.add_argument('--report', type=Path, metavar='DIR')
    _json_flag(p)

    p = sub.add_parser('tune', help='cycle-to-cycle tuning of the deceleration points')
    _run_options(p)
    p.add_argument('--cycles', type=_positive(int, '--cycles'), required=True, metavar='N')
    _json_flag(p)
    return parser


# --------------------------------------------------------------------------------------- helpers
def _default_bag(scenario: str) -> Path:
    return Path('bags') / f'{scenario}-{time.strftime("%Y%m%d-%H%M%S")}'


def run_options(args: argparse.Namespace, **extra: Any):
    """The lead's RunOptions from the shared options (clamp_harness.scenarios)."""
    scenarios = _load('clamp_harness.scenarios', 'the scenario table')
    if args.params is not None and not args.params.is_file():
        raise ConfigError(f'--params: file {args.params} does not exist')
    return scenarios.RunOptions(mold_mass_kg=args.mold_mass, clamp_percent=args.clamp_percent,
                                use_ff=args.ff, adc_bits=args.adc_bits,
                                velocity_estimator=args.velocity_estimator, svf_hz=args.svf_hz,
                                params_file=str(args.params) if args.params else None, actuator=args.actuator,
                                **extra)


def _scenario_values(scenario: str, opts) -> dict:
    scenarios = _load('clamp_harness.scenarios', 'the scenario table')
    plant_build = _load('clamp_plant.build', 'the plant')
    first = scenarios.node_values(scenario, opts)
    return scenarios.node_values(scenario, opts, plant_build.die_kiss_position(first['plant']))


# ------------------------------------------------------------------------------------ subcommands
def cmd_kinematics(args: argparse.Namespace) -> dict:
    kin = _load('clamp_plant.kinematics', 'the kinematics (clamp_plant.kinematics)')
    table = getattr(kin, 'kinematics_table', None)
    if table is None:
        raise _ModuleMissing('clamp_plant.kinematics has no kinematics_table(at=None) function')
    return {'rows': table(args.at) if args.at else table()}


def cmd_simulate(args: argparse.Namespace) -> dict:
    loop = _load('clamp_harness.loop', 'the in-process loop (clamp_harness.loop)')
    bag = args.bag or _default_bag(args.scenario)
    from .bags import BagRecorder  # noqa: PLC0415
    BagRecorder.check_new(bag)
    opts = run_options(args)
    runner = getattr(loop, 'simulate', None)
    if runner is not None:     # the lead's full command (summary + bag) when provided
        return runner(args.scenario, opts, bag=bag, log=jsonout.progress)
    result = loop.run_in_process(args.scenario, opts, log=jsonout.progress)
    summary = _load('clamp_harness.summary', 'the run summary').run_summary(result)
    summary['bag'] = None
    if result.failure:
        summary.setdefault('failure', result.failure)
    return summary


def launch_config(args: argparse.Namespace, values: dict | None = None, bag: Path | None = None):
    """LaunchConfig of a `clamp launch` (real nodes, node values from the scenario table)."""
    from .launcher import NODE_TABLE, LaunchConfig, NodeFault, with_parameters  # noqa: PLC0415
    opts = run_options(args, max_duration_s=args.max_duration)
    values = _scenario_values(args.scenario, opts) if values is None else values
    nodes = [with_parameters(n, values.get(n.name, {})) for n in NODE_TABLE]
    run_config = {'scenario': args.scenario, 'values': values,
                  'options': {k: v for k, v in vars(args).items() if k not in ('func',)}}
    return LaunchConfig(bag=bag or args.bag or _default_bag(args.scenario), mode=args.mode, nodes=nodes,
                        max_ticks=int(round(args.max_duration * 1000)), run_config=run_config,
                        tick_timeout_s=args.tick_timeout, log=jsonout.progress,
                        cpu_latency=getattr(args, 'cpu_latency', True),
                        faults=[NodeFault.parse(text, getattr(args, 'kill_linger', 0.0))
                                for text in getattr(args, 'kill', [])])


def cmd_launch(args: argparse.Namespace) -> dict:
    from .bags import BagRecorder  # noqa: PLC0415
    from .launcher import run_graph  # noqa: PLC0415
    bag = args.bag or _default_bag(args.scenario)
    BagRecorder.check_new(bag)
    config = launch_config(args, bag=bag)
    result = run_graph(config)
    out: dict[str, Any] = {'scenario': args.scenario}
    try:
        from .graph_result import summary_from_bag  # noqa: PLC0415
        out.update(summary_from_bag(result.bag, args.scenario, config.run_config['values']))
        from .faults import faults_seen  # noqa: PLC0415
        from .graph_result import recording_from_bag  # noqa: PLC0415
        out.update(faults_seen(recording_from_bag(result.bag).rows))
    except ImportError as exc:
        out['summary_error'] = f'run summary unavailable: {exc}'
    out.update(bag=result.bag, timing=result.timing, ticks=result.ticks, stopped_by=result.stopped_by,
               messages=result.messages)
    if out.get('limit_violations'):
        out['failed'] = True
    return out


def cmd_play(args: argparse.Namespace) -> dict:
    from .play import play  # noqa: PLC0415
    return play(args.bag, args.topics, args.record, args.into, log=jsonout.progress, fitted_model=args.fitted_model)


def cmd_export(args: argparse.Namespace) -> dict:
    from .bags import export_csv  # noqa: PLC0415
    return {'bag': str(args.bag), 'files': export_csv(args.bag, args.csv)}


def cmd_reindex(args: argparse.Namespace) -> dict:
    from .bags import reindex  # noqa: PLC0415
    return reindex(args.bag)


def cmd_compare(args: argparse.Namespace) -> dict:
    from .bags import COMPARE_IGNORED_TOPICS, compare_bags  # noqa: PLC0415
    for bag in (args.bag_a, args.bag_b):
        if not Path(bag).is_dir():
            raise ConfigError(f'bag {bag} does not exist')
    return compare_bags(args.bag_a, args.bag_b, () if args.include_all else COMPARE_IGNORED_TOPICS)


def _analysis_call(names: Sequence[str], *call_args: Any, **kwargs: Any) -> dict:
    analysis = _load('clamp_analysis', 'the analysis package (clamp_analysis)')
    for dotted in names:
        module_name, _, func = dotted.rpartition('.')
        try:
            module = importlib.import_module(f'clamp_analysis{"." + module_name if module_name else ""}')
        except ImportError:
            continue
        if hasattr(module, func):
            return getattr(module, func)(*call_args, **kwargs)
    del analysis
    raise _ModuleMissing(f'clamp_analysis provides none of {", ".join(names)}')


def cmd_import(args: argparse.Namespace) -> dict:
    if not args.file.is_file():
        raise ConfigError(f'measurement file {args.file} does not exist')
    from .bags import BagRecorder  # noqa: PLC0415
    BagRecorder.check_new(args.out)
    from .measurement_bag import import_measurement  # noqa: PLC0415
    return import_measurement(args.file, args.out)


def cmd_validate(args: argparse.Namespace) -> dict:
    for rec in [*args.recordings, *args.holdout]:
        if not Path(rec).exists():
            raise ConfigError(f'recording {rec} does not exist')
    validate = _load('clamp_analysis.validate', 'the validation pipeline (clamp_analysis.validate)')
    command = 'clamp validate ' + ' '.join(str(x) for x in args.recordings)
    if args.holdout:
        command += ' --holdout ' + ' '.join(str(x) for x in args.holdout)
    model_out = Path(args.report) / 'fitted_model.json' if args.report else None
    return validate.run_validation([str(r) for r in args.recordings], [str(r) for r in args.holdout],
                                   report_dir=args.report, log=jsonout.progress, model_out=model_out,
                                   command=command)


def cmd_tune(args: argparse.Namespace) -> dict:
    tune = _load('clamp_harness.tune', 'the tuner (clamp_harness.tune)')
    opts = run_options(args)
    opts = _load('clamp_harness.scenarios', 'the scenario table').resolved_options(opts)
    reference = {**tune.tuning_profile(opts.mold_mass_kg), **opts.overrides.get('reference', {})}
    opts.overrides = {**opts.overrides, 'reference': reference}
    return tune.tune(args.scenario, opts, cycles=args.cycles, log=jsonout.progress)


COMMANDS: dict[str, Callable[[argparse.Namespace], dict]] = {
    'kinematics': cmd_kinematics, 'simulate': cmd_simulate, 'launch': cmd_launch, 'play': cmd_play,
    'export': cmd_export, 'reindex': cmd_reindex, 'compare': cmd_compare, 'import': cmd_import,
    'validate': cmd_validate, 'tune': cmd_tune,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = f'{PROG} {args.command}'
    try:
        result = COMMANDS[args.command](args)
    except Interrupted as exc:
        jsonout.error(prog, str(exc))
        return 1
    except RunFailed as exc:
        jsonout.error(prog, str(exc))
        return 1
    except (ValueError, FileNotFoundError) as exc:   # every package's bad-input error is a ValueError
        jsonout.error(prog, str(exc))
        return 2
    except KeyboardInterrupt:
        jsonout.error(prog, 'interrupted')
        return 1
    if isinstance(result, dict):
        _mark_safety_stops(result)
    jsonout.emit(result, args.json)
    failed = bool(result.get('failed') or result.get('limit_violations') or result.get('failure')) \
        if isinstance(result, dict) else False
    return 1 if failed else 0


def _mark_safety_stops(result: dict) -> None:
    """A run the safety chain stopped (a watchdog latched the valve at 0 V, the controller halted on an
    obstacle or a sensor fault) did not do what it was run for: `safety_stops` lists them, the run failed
    (exit 1; the summary says why)."""
    from .faults import safety_stops  # noqa: PLC0415
    stops = safety_stops(result.get('faults', ()))
    if stops:
        result['safety_stops'] = stops
        result['failed'] = True


if __name__ == '__main__':
    sys.exit(main())
