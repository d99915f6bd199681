"""The `clamp` umbrella command (docs/cli-contract: ../shared/cli-contract.md).

Exit codes (clamp_harness.outcome, the same for every subcommand): 0 ok; 1 the run failed (a node died or timed
out, a limit was violated, the safety chain stopped the machine: `safety_stops`) or was interrupted (SIGINT/SIGTERM:
what was finished is written, flagged `complete: false`); 2 bad input with ONE clear message on stderr. Without
--json the last line on stdout is the outcome (`ok ...`, `FAILED: <reason>`, `STOPPED: <safety stop> ...`); with
--json exactly one JSON object goes to stdout (its `outcome` key holds that line); progress to stderr. Outputs are
checked before the work, written under a temporary name and moved into place (clamp_harness.outputs); an existing
output is replaced only with --force.
Every subcommand imports its owning module lazily, so a missing module gives a clear error instead of
breaking the whole command.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from clamp_plant.params import ACTUATORS   # the one table of actuators

from . import jsonout, outcome, outputs
from .errors import ConfigError, HarnessError, Interrupted, RunFailed

PROG = 'clamp'
SCENARIOS = ('closing', 'opening', 'cycle')
ESTIMATORS = ('stork', 'svf1', 'svf2')


class _BadUsage(ConfigError):
    """A command line argparse refused (exit 2, one line)."""

    def __init__(self, prog: str, message: str) -> None:
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """argparse with ONE error line on stderr and exit code 2 (main() reports it)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise _BadUsage(self.prog, message)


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


def _namespace(text: str) -> str:
    from .launch_config import namespace_error  # noqa: PLC0415
    error = namespace_error(text)
    if error is not None:
        raise argparse.ArgumentTypeError(error)
    return text


def _domain_id(text: str) -> int:
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise argparse.ArgumentTypeError(f'--domain-id must be a whole number in 0..232, got {text!r}')
    return int(text)


def _table_note(option: str) -> str:
    """' [unit], low .. high (default D)' of a run option, read from its node's parameter table
    (scenarios.OPTION_PARAMS), so the help cannot drift from the tables."""
    try:
        scenarios = importlib.import_module('clamp_harness.scenarios')
        from clamp_io.paramtable import table_by_name  # noqa: PLC0415
        node, name = scenarios.OPTION_PARAMS[option]
        param = table_by_name(scenarios.TABLES[node])[name]
    except (ImportError, KeyError):
        return ''
    unit = f' [{param.unit}]' if param.unit not in ('-', '1', '') else ''
    span = f', {param.low:g} .. {param.high:g}' if param.low is not None and param.high is not None else ''
    default = {True: 'on', False: 'off'}.get(param.default, param.default) if param.type is bool else param.default
    return f'{unit}{span} (default {default}; node {node}, parameter {name})'


def _run_options(parser: argparse.ArgumentParser, records_one_run: bool = True) -> None:
    """The options of a run. `records_one_run` False (tune: many cycles; its --bag records the tuned settings' run,
    its --plot is the tuning's own figure): the caller adds --bag and --plot."""
    parser.add_argument('scenario', choices=SCENARIOS, help='closing, opening or cycle (close, clamp, hold, ease, open)')
    # an option not given leaves the params file's value, else the parameter table's default (in the help)
    parser.add_argument('--mold-mass', type=_positive(float, '--mold-mass', True), default=None,
                        metavar='KG', help='mold mass on the moving platen' + _table_note('mold_mass_kg'))
    parser.add_argument('--clamp-percent', type=_positive(float, '--clamp-percent'), default=None,
                        metavar='P', help='clamp force setting in percent of the nominal'
                                          + _table_note('clamp_percent').replace('%', '%%'))
    parser.add_argument('--ff', dest='ff', action=argparse.BooleanOptionalAction, default=None,
                        help='velocity feed-forward from the reduced model, eqs. 4.3-4.4' + _table_note('use_ff'))
    parser.add_argument('--adc-bits', type=_positive(int, '--adc-bits'), default=None, metavar='N',
                        help='resolution of the I/O rack ADC channels' + _table_note('adc_bits'))
    parser.add_argument('--velocity-estimator', choices=ESTIMATORS, default=None,
                        help='velocity estimate of the controller: stork (eq. F.9), svf1 (F.4), svf2 (F.6)'
                             + _table_note('velocity_estimator'))
    parser.add_argument('--svf-hz', type=_positive(float, '--svf-hz'), default=None, metavar='F',
                        help='bandwidth of the state-variable filter (svf1/svf2)' + _table_note('svf_hz'))
    parser.add_argument('--params', type=Path, default=None, metavar='FILE.yaml',
                        help='ROS 2 parameter file (node: ros__parameters: {...}); options given override it '
                             '(default: none, the parameter tables)')
    parser.add_argument('--actuator', choices=ACTUATORS, default=None,
                        help='the plant\'s actuator and the controller built for it: thesis (force source, the thesis '
                             'controller) or hydraulic (flow valve, the flow-valve controller)' + _table_note('actuator'))
    if records_one_run:
        parser.add_argument('--bag', type=Path, default=None, metavar='DIR',
                            help='record the run there (default bags/<scenario>-<YYYYmmdd-HHMMSS>, -2, -3 ... when '
                                 'taken)')
        parser.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                            help='also draw the run (clamp plot) into FILE.png, its data into FILE.json '
                                 '(default: no plot)')
    _force_flag(parser)


def _force_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--force', action='store_true',
                        help='replace an existing output (default: refuse, nothing is written)')


def _json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object on stdout, the full result (default: a summary and the outcome '
                             'line)')
    parser.add_argument('--result', type=Path, default=None, metavar='FILE.json',
                        help='also write the full result there, with `complete` (default: not written)')


EXAMPLES = {
    'kinematics': 'clamp kinematics --at 1.59 0.89 0.005',
    'simulate': 'clamp simulate closing --mold-mass 10000 --no-ff --plot closing.png',
    'launch': 'clamp launch cycle --mode lockstep --bag bags/cycle-graph\n  '
              'clamp launch closing --mode realtime --kill plant:1.0',
    'play': 'clamp play bags/A --topics /io/valve --record bags/A-replay --plot replay.png',
    'export': 'clamp export bags/A --csv out/A      (pandas: pd.read_csv("out/A/plant__state.csv"))\n  '
              'clamp export bags/A --mat out/A.mat  (MATLAB: load("out/A.mat"); plot(plant__state.t_s, ...))',
    'reindex': 'clamp reindex bags/A',
    'compare': 'clamp compare bags/A bags/B --plot a_vs_b.png',
    'import': 'clamp import ../shared/measurements/M01.csv --out bags/M01',
    'validate': 'clamp validate M01.csv M03.csv --holdout M02.csv --report reports/val',
    'tune': 'clamp tune closing --cycles 10 --mold-mass 5000 --plot tuning.png\n  '
            'clamp tune opening --actuator hydraulic --fitted-model reports/val/fitted_model.json --cycles 6 '
            '--write-params tuned.yaml',
    'plot': 'clamp plot bags/A --out A.png\n  clamp plot bags/A bags/B --out A_vs_B.png',
}


def _sub(sub, name: str, help_text: str) -> argparse.ArgumentParser:
    return sub.add_parser(name, help=help_text, description=help_text, epilog=f'example:\n  {EXAMPLES[name]}',
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description='Digital twin of the clamp of a 12000 kN toggle-clamp machine',
                     epilog='every subcommand: clamp SUBCOMMAND --help (options with unit and default, an example)')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser, metavar='SUBCOMMAND')

    p = _sub(sub, 'kinematics', 'knee-lever table from the machine spec')
    p.add_argument('--at', type=float, nargs='+', metavar='X',
                   help='crosshead positions [m] (default the grid 0 .. 1.62 m in 10 mm steps)')
    _json_flag(p)

    p = _sub(sub, 'simulate', 'one run, all cores in one process')
    _run_options(p)
    _json_flag(p)

    p = _sub(sub, 'launch', 'the same run as a ROS 2 graph, one process per node')
    _run_options(p)
    p.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                   help='lockstep: the harness is the clock master; realtime: wall-clock 1 kHz (default lockstep)')
    p.add_argument('--max-duration', type=_positive(float, '--max-duration'), default=15.0, metavar='S',
                   help='end the run after this much simulated time [s] (default 15)')
    p.add_argument('--tick-timeout', type=_positive(float, '--tick-timeout'), default=1.0, metavar='S',
                   help='lockstep: a node silent this long [s, wall time] fails the run (default 1)')
    p.add_argument('--kill', action='append', default=[], metavar='NODE:T[:SIGNAL]',
                   help='fault injection: send SIGKILL (or SIGINT/SIGTERM) to NODE at T [s] (repeatable; default none)')
    p.add_argument('--no-cpu-latency', dest='cpu_latency', action='store_false',
                   help='real time: do not hold /dev/cpu_dma_latency at 0 during the run (default: hold it)')
    p.add_argument('--design', choices=('processes', 'composed'), default=None,
                   help='real time: one process per node, or the four nodes composed in one process with one '
                        'executor (default: ' + _realtime_design() + '; runs with --kill: processes)')
    p.add_argument('--kill-linger', type=_positive(float, '--kill-linger', True), default=0.0, metavar='S',
                   help='keep recording this long [s] after an injected kill before the run fails (default 0)')
    p.add_argument('--namespace', type=_namespace, default='', metavar='NS',
                   help='run the graph under this ROS namespace (every topic under NS, lockstep\'s clock NS/clock; '
                        'the bag keeps the table\'s names), e.g. --namespace /m1 (default: the root namespace)')
    p.add_argument('--domain-id', type=_domain_id, default=None, metavar='N',
                   help='ROS_DOMAIN_ID of the graph, 0..232: two launches with one --domain-id and different '
                        '--namespace run side by side in one domain (default: a free id in 1..100, reserved)')
    _json_flag(p)

    p = _sub(sub, 'play', 'republish a bag on its recorded timeline, recording the result')
    p.add_argument('bag', type=Path, metavar='BAG', help='the bag to republish (a folder)')
    p.add_argument('--topics', nargs='+', metavar='T', help='topics to republish (default /io/valve)')
    p.add_argument('--record', type=Path, metavar='BAG_OUT', help='record into (default BAG-play)')
    p.add_argument('--into', choices=('plant', 'graph'), default='plant',
                   help='plant: start the plant node alone; graph: a graph running in ROS_DOMAIN_ID (default plant)')
    p.add_argument('--fitted-model', type=Path, metavar='FILE',
                   help='--into plant: the plant runs this fitted model (clamp validate) instead of the thesis '
                        'model (default: the thesis model)')
    p.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                   help='draw the played bag and the recording overlaid into FILE.png (+ FILE.json) (default: none)')
    _json_flag(p)

    p = _sub(sub, 'export', 'every topic of a bag as CSV (t_s, stamp_ns, named columns) or one MATLAB file')
    p.add_argument('bag', type=Path, metavar='BAG', help='the bag (a folder)')
    target = p.add_mutually_exclusive_group(required=True)
    target.add_argument('--csv', type=Path, metavar='DIR',
                        help='one CSV per topic into this new folder (required: --csv or --mat)')
    target.add_argument('--mat', type=Path, metavar='FILE.mat',
                        help='one MATLAB file, a struct per topic (required: --csv or --mat)')
    _force_flag(p)
    _json_flag(p)

    p = _sub(sub, 'reindex', 'rebuild the metadata of a bag whose recorder died')
    p.add_argument('bag', type=Path, metavar='BAG', help='the bag folder (rewritten in place)')
    _json_flag(p)

    p = _sub(sub, 'compare', 'bag playback comparison')
    p.add_argument('bag_a', type=Path, metavar='BAG_A', help='first bag (a folder)')
    p.add_argument('bag_b', type=Path, metavar='BAG_B', help='second bag (a folder)')
    p.add_argument('--include-all', action='store_true',
                   help='also compare /run/config and /diagnostics/timing (wall-clock dependent; default: left out)')
    p.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                   help='draw both runs overlaid and their difference into FILE.png (+ FILE.json) (default: none)')
    _force_flag(p)
    _json_flag(p)

    p = _sub(sub, 'import', 'measurement (CSV + JSON sidecar) to a bag')
    p.add_argument('file', type=Path, metavar='FILE.csv', help='the measurement; its sidecar FILE.json beside it')
    p.add_argument('--out', type=Path, required=True, metavar='BAG', help='the bag folder to write (new; required)')
    _force_flag(p)
    _json_flag(p)

    p = _sub(sub, 'validate', 'residual -> effect -> add -> refit loop')
    p.add_argument('recordings', type=Path, nargs='+', metavar='REC',
                   help='measurements to fit (CSV with JSON sidecar; one machine_id)')
    p.add_argument('--holdout', type=Path, nargs='+', default=[], metavar='REC',
                   help='measurements held out: effects are accepted only when they lower their error (default none)')
    p.add_argument('--report', type=Path, metavar='DIR',
                   help='write summary.json, fitted_model.json and the plots into this new folder (default: none)')
    _force_flag(p)
    _json_flag(p)

    p = _sub(sub, 'tune', 'cycle-to-cycle tuning of the deceleration points')
    _run_options(p, records_one_run=False)
    p.add_argument('--bag', type=Path, default=None, metavar='DIR',
                   help='record there one run of the tuned settings (the deployable cycle\'s points, else the last '
                        'cycle\'s; nominal, no cycle variation), as clamp simulate records one (default: no bag; the '
                        'tuning cycles themselves are not recorded)')
    p.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                   help='draw the duration and each deceleration point\'s margin per cycle into FILE.png, its data '
                        'into FILE.json (default: no plot)')
    p.add_argument('--cycles', type=_positive(int, '--cycles'), required=True, metavar='N',
                   help='at most this many cycles (required)')
    p.add_argument('--fitted-model', type=Path, default=None, metavar='FILE',
                   help='tune on the twin this `clamp validate` fitted_model.json describes (plant fitted_model and '
                        'controller ff_model_file; checked: the run\'s machine and actuator) (default: none)')
    p.add_argument('--write-params', type=Path, default=None, metavar='OUT.yaml',
                   help='write the tuned setting as a ROS 2 params file (every node, plus a provenance block that '
                        'simulate / launch / tune --params check; docs/tuning.md) (default: not written)')
    p.add_argument('--margins', choices=('project', 'thesis'), default='project',
                   help='margin definition (clamp_reference.margins): project = 30 / 20 / 20 mm on the worst of the '
                        'cycle and the variation band corners; thesis = 30 / 20 / 45 mm on the cycle alone '
                        '(default project)')
    _json_flag(p)

    p = _sub(sub, 'plot', 'velocity vs position with the zone limits, the signals vs time, two runs overlaid')
    p.add_argument('bags', type=Path, nargs='+', metavar='BAG', help='one bag, or two to overlay')
    p.add_argument('--out', type=Path, required=True, metavar='FILE.png',
                   help='the figure; the series, axes and labels drawn go to FILE.json beside it (required)')
    _force_flag(p)
    _json_flag(p)
    return parser


# --------------------------------------------------------------------------------------- helpers
def _default_bag(scenario: str) -> Path:
    """bags/<scenario>-<timestamp>; a name another run took (same second) gets -2, -3, ..."""
    return outputs.unique_default(Path('bags'), scenario)


def _bag_target(args: argparse.Namespace) -> Path:
    """The bag of a run, checked before the work: new (or --force), its folder writable."""
    bag = args.bag or _default_bag(args.scenario)
    return outputs.check_target(bag, getattr(args, 'force', False), '--bag')


def _plot_target(args: argparse.Namespace) -> Path | None:
    """--plot FILE.png (and FILE.json), checked before the work."""
    out = getattr(args, 'plot', None)
    if out is None:
        return None
    if Path(out).suffix.lower() != '.png':
        raise ConfigError(f'--plot {out}: the figure is written as PNG; name it FILE.png')
    for target in (Path(out), Path(out).with_suffix('.json')):
        outputs.check_target(target, getattr(args, 'force', False), '--plot')
    return Path(out)


def _with_plot(result: dict, out: Path | None, bags: Sequence[Any], force: bool) -> dict:
    """Draw `bags` into `out` after the work; a failing plot is reported, the result is kept."""
    if out is None:
        return result
    from .plots import plot  # noqa: PLC0415
    try:
        result['plot'] = plot([b for b in bags if b], out, force)['out']
    except (ValueError, OSError) as exc:
        result['plot_error'] = f'--plot {out}: {exc}'
    return result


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
    opts = run_options(args)
    _scenario_values(args.scenario, opts)        # params and options refused before anything is made
    plot_out = _plot_target(args)
    bag = _bag_target(args)
    from .signal_guard import SignalGuard  # noqa: PLC0415  (not the launcher: rclpy-side imports)
    with SignalGuard() as guard, outputs.staged(bag, args.force, '--bag') as tmp:
        summary = loop.simulate(args.scenario, opts, bag=tmp, log=jsonout.progress,
                                stop_flag=lambda: guard.received is not None)
    summary['bag'] = str(bag)
    return _with_plot(summary, plot_out, [bag], args.force)


def _realtime_design() -> str:
    from .container import REALTIME_DESIGN  # noqa: PLC0415  (stdlib only: the CLI starts as fast)
    return REALTIME_DESIGN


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
                        cpu_latency=getattr(args, 'cpu_latency', True), design=getattr(args, 'design', None),
                        namespace=getattr(args, 'namespace', ''), domain_id=getattr(args, 'domain_id', None),
                        faults=[NodeFault.parse(text, getattr(args, 'kill_linger', 0.0))
                                for text in getattr(args, 'kill', [])])


def cmd_launch(args: argparse.Namespace) -> dict:
    from .launcher import run_graph  # noqa: PLC0415
    import dataclasses  # noqa: PLC0415
    values = _scenario_values(args.scenario, run_options(args))      # refused before anything is made
    plot_out = _plot_target(args)
    # the whole launch (faults, namespace, nodes) is checked before a default bag name is reserved
    config = launch_config(args, values, bag=args.bag or Path('bags') / f'{args.scenario}-unnamed')
    bag = _bag_target(args)
    config = dataclasses.replace(config, bag=bag)
    outputs.release(bag)    # a default name's reservation: the recorder makes the folder itself
    if bag.exists():        # --force: the old bag goes only now, the graph records live into the named folder
        import shutil  # noqa: PLC0415
        shutil.rmtree(bag)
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
    out.update(bag=result.bag, mode=result.mode, timing=result.timing, ticks=result.ticks, stopped_by=result.stopped_by,
               messages=result.messages, complete=True)
    if result.mode == 'realtime':
        from .rt_cause import classify_run  # noqa: PLC0415
        out['design'] = config.resolved_design
        out['trip_cause'] = classify_run(out.get('faults') or [], result.timing_rows, result.steal_samples)
    if out.get('limit_violations'):
        out['failed'] = True
    return _with_plot(out, plot_out, [result.bag], args.force)


def cmd_play(args: argparse.Namespace) -> dict:
    from .bags import bag_types  # noqa: PLC0415
    from .play import play  # noqa: PLC0415
    if Path(args.bag).is_dir():     # a bag that cannot be read (truncated: the reindex hint) is refused first
        bag_types(args.bag)
    record = args.record if args.record is not None else args.bag.with_name(args.bag.name + '-play')
    outputs.check_target(record, False, '--record')
    plot_out = _plot_target(args)
    result = play(args.bag, args.topics, record, args.into, log=jsonout.progress, fitted_model=args.fitted_model)
    return _with_plot(result, plot_out, [args.bag, result.get('bag')], False)


def cmd_export(args: argparse.Namespace) -> dict:
    from .bags import bag_types, export_csv, export_mat  # noqa: PLC0415
    target = args.csv if args.csv is not None else args.mat
    what = '--csv' if args.csv is not None else '--mat'
    if what == '--mat' and target.suffix.lower() != '.mat':
        raise ConfigError(f'--mat {target}: name the MATLAB file FILE.mat')
    outputs.check_target(target, args.force, what)
    bag_types(args.bag)             # a bag that cannot be read is refused before anything is written
    with outputs.staged(target, args.force, what) as tmp:
        files = export_csv(args.bag, tmp) if what == '--csv' else export_mat(args.bag, tmp)
    files = [str(target / Path(f).name) if what == '--csv' else str(target) for f in files]
    return {'bag': str(args.bag), 'files': files, ('csv' if what == '--csv' else 'mat'): str(target)}


def cmd_reindex(args: argparse.Namespace) -> dict:
    from .bags import reindex  # noqa: PLC0415
    return reindex(args.bag)


def cmd_compare(args: argparse.Namespace) -> dict:
    from .bags import COMPARE_IGNORED_TOPICS, compare_bags  # noqa: PLC0415
    for bag in (args.bag_a, args.bag_b):
        if not Path(bag).is_dir():
            raise ConfigError(f'bag {bag} does not exist')
    plot_out = _plot_target(args)
    result = compare_bags(args.bag_a, args.bag_b, () if args.include_all else COMPARE_IGNORED_TOPICS)
    return _with_plot(result, plot_out, [args.bag_a, args.bag_b], args.force)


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
    outputs.check_target(args.out, args.force, '--out')
    from .measurement_bag import import_measurement  # noqa: PLC0415
    with outputs.staged(args.out, args.force, '--out') as tmp:
        result = import_measurement(args.file, tmp)
    result['bag'] = str(args.out)
    return result


def cmd_validate(args: argparse.Namespace) -> dict:
    for rec in [*args.recordings, *args.holdout]:
        if not Path(rec).exists():
            raise ConfigError(f'recording {rec} does not exist')
    if args.report is not None:
        outputs.check_target(args.report, args.force, '--report')
    validate = _load('clamp_analysis.validate', 'the validation pipeline (clamp_analysis.validate)')
    command = 'clamp validate ' + ' '.join(str(x) for x in args.recordings)
    if args.holdout:
        command += ' --holdout ' + ' '.join(str(x) for x in args.holdout)
    call = dict(log=jsonout.progress, command=command)
    if args.report is None:
        return validate.run_validation([str(r) for r in args.recordings], [str(r) for r in args.holdout], **call)
    with outputs.staged(args.report, args.force, '--report') as tmp:
        result = validate.run_validation([str(r) for r in args.recordings], [str(r) for r in args.holdout],
                                         report_dir=tmp, model_out=tmp / 'fitted_model.json', **call)
        result['model_file'] = str(args.report / 'fitted_model.json')
        result['report'] = str(args.report)
        from .plots import write_waterfall  # noqa: PLC0415
        write_waterfall(result, tmp / 'residual_waterfall.png')
        result['complete'] = not result.get('interrupted')
        (tmp / 'summary.json').write_text(jsonout.dumps_indented(result))
    jsonout.progress(f'report in {args.report} (summary.json, fitted_model.json, residual_waterfall.png, plots)')
    return result


def cmd_tune(args: argparse.Namespace) -> dict:
    tune = _load('clamp_harness.tune', 'the tuner (clamp_harness.tune)')
    scenarios = _load('clamp_harness.scenarios', 'the scenario table')
    from clamp_reference.margins import margin_definition  # noqa: PLC0415
    plot_out = _plot_target(args)
    if args.write_params is not None:
        if args.write_params.suffix.lower() not in ('.yaml', '.yml'):
            raise ConfigError(f'--write-params {args.write_params}: a ROS 2 params file; name it FILE.yaml')
        outputs.check_target(args.write_params, args.force, '--write-params')
    if args.fitted_model is not None and not args.fitted_model.is_file():
        raise ConfigError(f'--fitted-model: file {args.fitted_model} does not exist')
    bag = outputs.check_target(args.bag, args.force, '--bag') if args.bag is not None else None
    opts = run_options(args, fitted_model=str(args.fitted_model) if args.fitted_model else None)
    opts = scenarios.resolved_options(opts)
    values = _scenario_values(args.scenario, opts)      # refused before any cycle runs (machine, actuator, file)
    definition = margin_definition(args.margins)
    reference = {**tune.tuning_profile(opts.mold_mass_kg, values['plant']['actuator']),
                 **opts.overrides.get('reference', {})}
    file_reference = scenarios._file_values(opts)['reference']      # what the params file sets stays
    reference = {k: v for k, v in reference.items() if k not in file_reference}
    opts.overrides = {**opts.overrides, 'reference': reference}
    result = tune.tune(args.scenario, opts, cycles=args.cycles, log=jsonout.progress, definition=definition)
    result['complete'] = not result.get('interrupted')
    if args.write_params is not None:
        try:
            doc = tune.tuned_params(args.scenario, opts, result, definition)
        except tune.TuneError as exc:
            result.update(failed=True, failure=f'--write-params {args.write_params} not written: {exc}')
        else:
            tune.write_tuned_params(args.write_params, doc, args.force)
            prov = doc[scenarios.PROVENANCE_SECTION]['ros__parameters']
            result['params_file'] = str(args.write_params)
            result['provenance'] = prov
            jsonout.progress(f'tuned params (cycle {prov["deployed_cycle"]}) written to {args.write_params}')
    if bag is not None and not result.get('interrupted'):
        result.update(_record_tuned_run(args, opts, result, definition, tune, bag))
    if plot_out is not None:
        from .plots import plot_tuning  # noqa: PLC0415
        result['plot'] = plot_tuning(result, plot_out, args.force)['out']
    return result


def _record_tuned_run(args, opts, result: dict, definition, tune, bag: Path) -> dict:
    """tune --bag: one nominal run of the tuned settings recorded as `clamp simulate` records one."""
    loop = _load('clamp_harness.loop', 'the in-process loop (clamp_harness.loop)')
    row = tune.deployable_cycle(result, definition)
    points = dict(row['decel_points_m']) if row is not None else dict(result.get('final_decel_points_m') or {})
    which = f'cycle {row["cycle"]} (deployable)' if row is not None else 'the last cycle (none deployable)'
    run_opts = tune.with_points(opts, points)
    jsonout.progress(f'recording the tuned settings ({which}) into {bag}')
    with outputs.staged(bag, args.force, '--bag') as tmp:
        summary = loop.simulate(args.scenario, run_opts, bag=tmp, log=jsonout.progress)
    return {'bag': str(bag), 'bag_points_m': points, 'bag_points_from': which,
            'bag_duration_s': summary.get('duration_s'), 'bag_limit_violations': len(summary.get('limit_violations') or [])}


def cmd_plot(args: argparse.Namespace) -> dict:
    from .plots import plot  # noqa: PLC0415
    return plot(args.bags, args.out, args.force)


COMMANDS: dict[str, Callable[[argparse.Namespace], dict]] = {
    'kinematics': cmd_kinematics, 'simulate': cmd_simulate, 'launch': cmd_launch, 'play': cmd_play,
    'export': cmd_export, 'reindex': cmd_reindex, 'compare': cmd_compare, 'import': cmd_import,
    'validate': cmd_validate, 'tune': cmd_tune, 'plot': cmd_plot,
}


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except _BadUsage as exc:
        return _refused(exc.prog, argparse.Namespace(json='--json' in argv), str(exc), outcome.EXIT_BAD_INPUT)
    prog = f'{PROG} {args.command}'
    result_checked = False
    try:
        with _sigterm_as_interrupt():
            if getattr(args, 'result', None) is not None:
                outputs.check_target(args.result, getattr(args, 'force', False), '--result')
                result_checked = True
            result = COMMANDS[args.command](args)
    except (Interrupted, KeyboardInterrupt) as exc:
        return _refused(prog, args, f'interrupted ({exc or "SIGINT"}); what was finished is written with '
                                    'complete: false', outcome.EXIT_FAILED, result_checked, interrupted=True)
    except RunFailed as exc:
        return _refused(prog, args, str(exc), outcome.EXIT_FAILED, result_checked)
    except (ValueError, FileNotFoundError) as exc:   # every package's bad-input error is a ValueError
        return _refused(prog, args, str(exc), outcome.EXIT_BAD_INPUT)
    except OSError as exc:                           # a write failed after the checks (the message names where
        return _refused(prog, args, str(exc), outcome.EXIT_FAILED, result_checked)  # the computed result was kept)
    except Exception as exc:                         # a bug: one line all the same, the traceback on request
        if os.environ.get('CLAMP_TRACEBACK'):
            raise
        return _refused(prog, args, f'internal error {type(exc).__name__}: {exc} (CLAMP_TRACEBACK=1 shows where)',
                        outcome.EXIT_FAILED, result_checked)
    if not isinstance(result, dict):
        result = {'result': result}
    _mark_safety_stops(result)
    code, line = outcome.outcome(args.command, result)
    if code != outcome.EXIT_OK and not result.get('failure'):
        result['failure'] = line.split(': ', 1)[1] if ': ' in line else line
    result['outcome'] = line
    result.setdefault('complete', not result.get('interrupted'))
    if getattr(args, 'result', None) is not None:
        try:
            outputs.write_json(args.result, result, bool(result['complete']), getattr(args, 'force', False),
                               '--result')
        except OSError as exc:       # after the work: the result still goes to stdout, the run counts as failed
            jsonout.error(prog, f'--result {args.result} not written ({exc}); the result follows on stdout')
            code = max(code, outcome.EXIT_FAILED)
    if args.json:
        jsonout.emit(result, True)
    else:
        view = outcome.terminal_view({k: v for k, v in result.items()     # an ok run's `failure: None` is noise
                                      if k != 'outcome' and not (k == 'failure' and v is None)})
        jsonout.emit(view, False)
        print(line, flush=True)
    return code


def _refused(prog: str, args: argparse.Namespace, message: str, code: int, write_result: bool = False,
             interrupted: bool = False) -> int:
    """One line on stderr; without --json the outcome line on stdout as well. A command that failed after its
    checks (exit 1, `write_result`) still writes its --result file: the failure, `complete: false` (bad input,
    exit 2, writes nothing)."""
    first = message.strip().splitlines()[0] if message.strip() else 'unknown error'
    jsonout.error(prog, message)
    if write_result and getattr(args, 'result', None) is not None:
        try:
            outputs.write_json(args.result, {'command': prog, 'outcome': f'FAILED: {first}', 'failure': first,
                                             'interrupted': interrupted}, False, getattr(args, 'force', False),
                               '--result')
        except OSError as exc:
            jsonout.error(prog, f'--result {args.result} not written ({exc})')
    if not getattr(args, 'json', False):
        print(f'FAILED: {first}', flush=True)
    return code


class _sigterm_as_interrupt:
    """SIGTERM as SIGINT for the whole command (KeyboardInterrupt: exit 1, `interrupted`), so that a command
    without a run loop of its own (export, compare, plot, import, ...) ends as the run loops do instead of
    dying with the signal's code and a temporary output left behind. A run loop's SignalGuard takes both
    signals over while it runs and gives them back."""

    def __enter__(self):
        import signal  # noqa: PLC0415
        import threading  # noqa: PLC0415
        self._saved = None
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._saved = signal.signal(signal.SIGTERM, self._raise)
        return self

    @staticmethod
    def _raise(signum, _frame):
        raise KeyboardInterrupt('SIGTERM')

    def __exit__(self, *exc):
        if self._saved is not None:
            import signal  # noqa: PLC0415
            signal.signal(signal.SIGTERM, self._saved)
        return False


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
