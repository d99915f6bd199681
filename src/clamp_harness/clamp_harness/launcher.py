"""Run the node graph, one OS process per node, with the harness as clock master and recorder.

Graph protocol (DESIGN.md): in lockstep the harness publishes /clock = k ms, waits until every node
has published its tick-k answers (NodeSpec.answers; the `tick` field of the Float64MultiArray layout
in clamp_io.topics) and only then publishes k+1. A node that does not answer within
`tick_timeout_s` (1 s wall) or whose process exits is named, the others are stopped and the run
fails (RunFailed, exit 1); the bag is closed and readable in every case. SIGINT/SIGTERM to the
harness stop every child (process groups), finalize the bag and raise Interrupted (exit 1).

Fault injection (LaunchConfig.faults, NodeFault): a node is sent SIGKILL or SIGINT at a given simulated
(lockstep) or wall (real time, since the epoch) time. The run then fails naming that node, at once or --
with ``linger_s`` -- after recording the rest of the graph for that long (e.g. the I/O rack's watchdog
and the plant coasting after the controller died). The faults are recorded in /run/config.

Each run uses one ROS_DOMAIN_ID (1..100) derived from the harness PID and reserved with a lock file
so that parallel runs do not see each other; discovery is restricted to localhost.

The launcher's parts, one module per job (re-exported here): launch_config (nodes, faults, LaunchConfig), dds_env
(domain ids, the Fast DDS profile and environment), rt_process (the node processes and Linux real-time control),
signal_guard (SIGINT/SIGTERM), clock_master (the harness node); here the run loops (GraphRun).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

from clamp_io.schedule import WAIT_FOR_PEERS_PARAM
from clamp_io.topics import LOOP_NODES

from .bags import BagRecorder
from .errors import RunFailed
from .fields import NS_PER_TICK
from .rt_cause import parse_steal
from .timing import lockstep_timing, realtime_timing
from .topic_table import CLOCK_TOPIC, GRAPH_READY_TOPIC, project_topics
# the launcher's parts, one module per job (re-exported: `from clamp_harness.launcher import X` as before)
from .clock_master import ClockMaster, _msg_class, _rclpy_qos, make_executor  # noqa: F401
from .dds_env import (DOMAIN_LOCK_DIR, GRAPH_DDS_PROFILE, _environment_domain, _harness_environment,  # noqa: F401
                      graph_environment, reserved_domain_id)
from .launch_config import (CONTAINER, DESIGNS, KILL_SIGNALS, MODES, NODE_TABLE, REALTIME_DESIGN,  # noqa: F401
                            LaunchConfig, LaunchResult, NodeFault, NodeSpec, module_node, with_parameters)
from .rt_process import (LOOP_CPU, NodeProcess, _die_with_parent, _set_affinity, cpu_latency_request,  # noqa: F401
                         leave_loop_cpu, namespace_args, node_argv, process_threads, realtime_cpus, set_realtime_priority,
                         write_params_file)
from .signal_guard import SignalGuard, _SignalGuard  # noqa: F401


class GraphRun:
    """One graph run (use run_graph())."""

    def __init__(self, config: LaunchConfig) -> None:
        self.config = config
        self.processes: list[NodeProcess] = []
        self.log = config.log
        self.injected: dict[str, tuple[NodeFault, int, float]] = {}   # node -> (fault, tick, monotonic time)

    def _inject(self, tick: int, t_s: float, epoch_ns: int | None = None) -> None:
        """Send the faults that are due at time t_s (tick; real time: with `epoch_ns` the tick the signal went
        out in -- the timer thread may be late -- read just before sending it: read after, a preemption of this
        thread between the two made the logged tick up to 6 ticks later than the node's death)."""
        for fault in self.config.faults:
            if fault.node in self.injected or t_s < fault.at_s - 1e-9 or not self.processes:
                continue
            proc = next(p for p in self.processes if p.name == fault.node)
            if proc.rt_priority:
                leave_loop_cpu(proc.popen.pid)
            if epoch_ns is not None:
                tick = int((time.time_ns() - epoch_ns) // NS_PER_TICK)
            try:
                os.killpg(proc.popen.pid, getattr(signal, fault.signal))
            except ProcessLookupError:
                pass
            self.injected[fault.node] = (fault, tick, time.monotonic())
            self.log(f'clamp launch: fault injected: {fault.signal} to {fault.node} at tick {tick}')

    def _check_processes(self, tick: int) -> None:
        for proc in self.processes:
            if proc.poll() is not None:
                injected = self.injected.get(proc.name)
                if injected is not None and time.monotonic() - injected[2] < injected[0].linger_s:
                    continue                                   # recording the aftermath of the fault
                tail = proc.tail()
                cause = f' (injected fault: {injected[0].signal} at tick {injected[1]})' if injected else ''
                raise RunFailed(f'node {proc.name} {proc.describe_exit()} at tick {tick}{cause}'
                                + (f'; last output:\n{tail}' if tail else ''), node=proc.name)

    def _wait_discovery(self, master: ClockMaster, guard: _SignalGuard) -> None:
        deadline = time.monotonic() + self.config.discovery_timeout_s
        nodes = self.config.nodes
        if self.config.mode == 'realtime':   # no /clock in real time
            nodes = [replace(n, listens=tuple(t for t in n.listens if t != CLOCK_TOPIC)) for n in nodes]
        missing = [n.name for n in nodes]
        while time.monotonic() < deadline:
            guard.check()
            self._check_processes(-1)
            master.spin_once(0.05)
            missing = self._graph_missing(master, nodes)
            if not missing and self._stays_complete(master, nodes, guard):
                return
        raise RunFailed(f'discovery timed out after {self.config.discovery_timeout_s:.0f} s; '
                        f'not matched: {", ".join(missing)}', node=missing[0] if missing else None)

    def _stays_complete(self, master: ClockMaster, nodes, guard: _SignalGuard) -> bool:
        """The graph stays complete for `settle_s`: the harness sees every endpoint matched with its own, and the
        nodes' matching among themselves (which it cannot see) gets that long to follow."""
        settle_end = time.monotonic() + self.config.settle_s
        while time.monotonic() < settle_end:
            guard.check()
            master.spin_once(0.02)
            if self._graph_missing(master, nodes):
                return False
        return True

    def _graph_missing(self, master: ClockMaster, nodes) -> list[str]:
        """What the graph still lacks before tick 0: endpoints not matched in the harness's view and, in
        lockstep, nodes that report on /graph/ready (the project's nodes) but have not yet: a node reports once its
        own ends of its loop links are matched, and a node that opened its start gate on its own view answers tick
        0 at once, so a peer whose reader has not yet matched that writer would never get the answer (volatile loop
        topics; seen with the controller started first). A node without a /graph/ready publisher (a foreign
        simulator, a test's stand-in) is taken as the harness sees it."""
        missing = master.graph_missing(nodes)
        if missing or self.config.mode != 'lockstep':
            return missing
        if master.formation.mismatch() is not None:
            raise RunFailed(master.formation.mismatch())
        return [f'{n} (not ready on {GRAPH_READY_TOPIC})' for n in master.not_ready()]

    def _lockstep(self, master: ClockMaster, guard: _SignalGuard) -> tuple[int, dict[str, Any], str]:
        cfg = self.config
        trips: list[float] = []
        wall_start = time.perf_counter()
        last_flush = wall_start
        ticks = 0
        stopped_by = 'max_ticks'
        for tick in range(cfg.max_ticks):
            guard.check()
            if cfg.clock_driver is not None:
                for topic, msg in cfg.clock_driver(tick):
                    master.publisher(master.specs[topic]).publish(msg)
            if cfg.pace_s > 0:
                while (wait := wall_start + tick * cfg.pace_s - time.perf_counter()) > 0:
                    master.spin_once(wait)
            if cfg.faults:
                self._inject(tick, tick * NS_PER_TICK * 1e-9)
            t0 = time.perf_counter()
            master.publish_clock(tick)
            # tick 0 waits for every node's StartGate (its links to the other nodes matched) as well
            deadline = t0 + (max(cfg.tick_timeout_s, cfg.discovery_timeout_s) if tick == 0 else cfg.tick_timeout_s)
            while master.pending:
                master.spin_once(0.005)
                now = time.perf_counter()
                if master.pending and now > deadline:
                    self._check_processes(tick)
                    missing = master.missing_nodes()
                    names = ', '.join(f'{n} ({", ".join(t)})' for n, t in missing.items())
                    raise RunFailed(f'tick {tick}: no answer within {cfg.tick_timeout_s:g} s from {names}',
                                    node=next(iter(missing)))
                if guard.received is not None:
                    guard.check()
                if master.pending and now - t0 > 0.05:
                    self._check_processes(tick)
            trips.append(time.perf_counter() - t0)
            ticks = tick + 1
            if t0 - last_flush > 0.5:
                master.recorder.flush()
                self._check_processes(tick)
                last_flush = t0
            if master.stop_requested_tick is not None:
                stopped_by = f'{cfg.stop_topic}:{cfg.stop_field}'
                break
        # collect stragglers (e.g. /plant/state of the last tick) for a moment
        end = time.perf_counter() + 0.05
        while time.perf_counter() < end:
            master.spin_once(0.01)
        return ticks, lockstep_timing(trips, time.perf_counter() - wall_start), stopped_by

    def _realtime(self, master: ClockMaster, guard: _SignalGuard, epoch_ns: int) -> tuple[int, dict, str]:
        cfg = self.config
        # the recorder runs at the nodes' priority: a recorder left at normal (or lower) priority is starved
        # by the loop and loses messages once the 0.1 s QoS history overflows; below them, a node that hogs
        # its CPU would also keep the harness from stopping the run (seen once: 15 min until killed)
        saved_policy = os.sched_getscheduler(0), os.sched_getparam(0)
        saved_cpus = os.sched_getaffinity(0)
        # every thread of the harness, the recorder's DDS threads included: they were started with the node,
        # before this, and a Linux thread keeps its own policy and CPU set (ftrace showed the recorder's
        # shared-memory listener at normal priority on the loop CPU, starved there for up to 0.3 s)
        for tid in process_threads():
            set_realtime_priority(tid, cfg.rt_priority)
            if realtime_cpus('harness'):
                _set_affinity(tid, realtime_cpus('harness'))
        import gc
        gc.collect()
        gc.freeze()
        try:
            with cpu_latency_request(cfg.cpu_latency) as held:
                ticks, timing, stopped_by = self._realtime_run(master, guard, epoch_ns)
            timing['loop_cpu_polling'] = held
            return ticks, timing, stopped_by
        finally:
            for tid in process_threads():
                try:
                    os.sched_setscheduler(tid, *saved_policy)
                except OSError:
                    pass
                _set_affinity(tid, saved_cpus)

    def _realtime_run(self, master: ClockMaster, guard: _SignalGuard, epoch_ns: int) -> tuple[int, dict, str]:
        cfg = self.config
        if time.time_ns() > epoch_ns:
            raise RunFailed(f'discovery took longer than startup_s = {cfg.startup_s} s; raise it')
        while time.time_ns() < epoch_ns:
            guard.check()
            master.spin_once(0.01)
        wall_start = time.perf_counter()
        end_ns = epoch_ns + cfg.max_ticks * NS_PER_TICK
        timers = [threading.Timer(max(0.0, (epoch_ns - time.time_ns()) * 1e-9 + f.at_s),
                                  lambda f=f: self._inject(int(round(f.at_s * 1e3)), f.at_s, epoch_ns))
                  for f in cfg.faults]
        for timer in timers:     # the signal goes out at its wall time, whatever the loop is doing
            timer.daemon = True
            timer.start()
        stopped_by = 'max_ticks'
        last_check = wall_start
        self.steal_samples = []
        while time.time_ns() < end_ns:
            guard.check()
            master.spin_once(0.01 if not cfg.faults else 0.002)
            self._sample_steal(epoch_ns)
            now = time.perf_counter()
            if cfg.faults:
                t_s = (time.time_ns() - epoch_ns) * 1e-9
                if self.injected and now - last_check > 0.02:
                    self._check_processes(int(t_s * 1e3))
            if now - last_check > 0.2:
                self._check_processes(int((time.time_ns() - epoch_ns) // NS_PER_TICK))
                master.recorder.flush()
                last_check = now
            if master.stop_requested_tick is not None:
                stopped_by = f'{cfg.stop_topic}:{cfg.stop_field}'
                break
        for timer in timers:
            timer.cancel()
        wall_s = time.perf_counter() - wall_start
        ticks = min(cfg.max_ticks, int(round(wall_s * 1e3)))
        timing = realtime_timing(master.timing_rows, ticks, wall_s, master.receive_offsets_s)
        if len(self.steal_samples) > 1:      # the host probe's total over the run
            timing['loop_cpu_steal_ms'] = (self.steal_samples[-1][1] - self.steal_samples[0][1]) * 1e-6
        return ticks, timing, stopped_by

    def _sample_steal(self, epoch_ns: int) -> None:
        """The independent host probe of a real-time run: the loop CPU's steal time (/proc/stat), read about every
        10 ms by the harness (on the other CPU); rt_cause tells a host stall by it."""
        try:
            steal = parse_steal(Path('/proc/stat').read_text(), LOOP_CPU)
        except OSError:
            return
        if steal is not None:
            self.steal_samples.append((time.time_ns() - epoch_ns, steal))

    def _start_nodes(self, launch_dir: Path, env: Mapping[str, str], epoch_ns: int) -> None:
        """One process per node, with the run's parameters file (and, in real time, the epoch)."""
        cfg = self.config
        sim_time = cfg.mode == 'lockstep'
        launch_dir.mkdir()
        params_file = launch_dir / 'params.yaml'
        common: dict[str, Any] = {}
        if cfg.mode == 'realtime':
            common['start_time_ns'] = epoch_ns
            common['realtime_priority'] = cfg.rt_priority      # the nodes' own set-up follows the launcher's choice
        if {n.name for n in cfg.nodes} != set(LOOP_NODES):   # not the whole loop (play): no peers to wait for
            common[WAIT_FOR_PEERS_PARAM] = False
        write_params_file(params_file, cfg.nodes, common, cfg.namespace)
        if cfg.resolved_design == 'composed':    # the four nodes in one process (clamp_harness.container)
            spec = NodeSpec(CONTAINER, (sys.executable, '-m', 'clamp_harness.container'), ())
            argv = [*spec.command, '--ros-args', '-p', 'use_sim_time:=false', '--params-file', str(params_file),
                    *namespace_args(cfg.namespace, False)]
            self.processes.append(NodeProcess(spec, argv, env, launch_dir / f'{CONTAINER}.log',
                                              rt_priority=cfg.rt_priority, cpus=realtime_cpus(CONTAINER)))
            return
        for spec in cfg.nodes:
            self.processes.append(NodeProcess(spec, node_argv(spec, params_file, sim_time, cfg.namespace), env,
                                              launch_dir / f'{spec.name}.log',
                                              rt_priority=0 if sim_time else cfg.rt_priority,
                                              cpus=None if sim_time else realtime_cpus(spec.name)))

    def run(self) -> LaunchResult:
        import rclpy  # noqa: PLC0415
        from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415
        cfg = self.config
        BagRecorder.check_new(cfg.bag)
        topics = list(project_topics() if cfg.topics is None else cfg.topics)
        domain = _environment_domain() if cfg.attach else reserved_domain_id(cfg.domain_id)
        with _SignalGuard() as guard, domain as domain_id:
            env = dict(os.environ) if cfg.attach else graph_environment(domain_id)
            epoch_ns = time.time_ns() + int(cfg.startup_s * 1e9)
            run_config = {**dict(cfg.run_config), 'mode': cfg.mode, 'domain_id': domain_id,
                          'nodes': [n.name for n in cfg.nodes],
                          'faults': [vars(f) for f in cfg.faults], 'attached': cfg.attach,
                          'design': cfg.resolved_design, 'namespace': cfg.namespace,
                          'start_time_ns': epoch_ns if cfg.mode == 'realtime' else None}
            recorder = BagRecorder(cfg.bag, topics=topics, run_config=run_config, machine=cfg.machine)
            recorder.open()
            context = None
            master = None
            try:
                if not cfg.attach:
                    self._start_nodes(cfg.bag / 'launch', env, epoch_ns)
                with _harness_environment(env):
                    context = rclpy.Context()
                    rclpy.init(context=context, domain_id=domain_id,
                               signal_handler_options=SignalHandlerOptions.NO)
                    master = ClockMaster(context, topics, recorder, cfg.nodes, cfg.mode,
                                         cfg.stop_topic, cfg.stop_field, cfg.publish_topics, cfg.namespace)
                master.epoch_ns = epoch_ns if cfg.mode == 'realtime' else 0
                self.log(f'clamp launch: domain {domain_id}{", namespace " + cfg.namespace if cfg.namespace else ""}, waiting for {len(cfg.nodes)} nodes'
                         + (f' ({", ".join(n.name for n in cfg.nodes)}, started by the user)' if cfg.attach else ''))
                self._wait_discovery(master, guard)
                self.log(f'clamp launch: graph matched, running {cfg.mode}'
                         + (f' ({cfg.resolved_design})' if cfg.mode == 'realtime' else ''))
                if cfg.mode == 'lockstep':
                    ticks, timing, stopped_by = self._lockstep(master, guard)
                else:
                    ticks, timing, stopped_by = self._realtime(master, guard, epoch_ns)
                timing['rss_mb'] = {p.name: p.rss_mb() for p in self.processes}   # end of run, before stop
                return LaunchResult(str(cfg.bag), cfg.mode, ticks, timing, dict(recorder.counts),
                                    domain_id, stopped_by, list(master.timing_rows) if cfg.mode == 'realtime' else [],
                                    list(getattr(self, 'steal_samples', [])))
            except BaseException:
                recorder.mark_incomplete()      # interrupted or failed: the bag says complete: false
                raise
            finally:
                for proc in self.processes:
                    proc.stop()
                if master is not None:
                    master.destroy()
                if context is not None and context.ok():
                    context.try_shutdown()
                recorder.close()


def run_graph(config: LaunchConfig) -> LaunchResult:
    """Start the graph, run it in lockstep or real time, record everything into config.bag."""
    return GraphRun(config).run()
