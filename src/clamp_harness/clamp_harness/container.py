"""The loop's four nodes composed in ONE process for real time (the ROS composition idea, a component container):
still four rclpy nodes -- io_rack, plant, reference, controller -- with their own names, parameters and the same
topics, but one executor and one thread.

    python -m clamp_harness.container --ros-args -p use_sim_time:=false --params-file PARAMS.yaml
    (clamp launch --mode realtime --design composed starts it so; PARAMS.yaml has a section per node)

The one thread runs the I/O rack's tick itself when it is due (schedule.WallClockTicks through
IoRackNode.run_due_tick) and, right after it, the tick's chain in causal order (schedule.TICK_CHAIN through
runtime.take_chain): the rack publishes M_k and V_k, the plant integrates V_k and answers Y_{k+1}, the reference and
the controller answer R_{k+1} and U_{k+1}, the rack stores Y_{k+1} and U_{k+1} -- each message taken from its
subscription as soon as it is there (intra-process delivery within publish()), in one pass. Between ticks the
executor runs the rest (timers, /graph/done, parameters). Nothing waits for the GIL (no clock thread) or for another
process to be scheduled (four Python processes on two CPUs), and nothing of tick k waits in the executor's queue
behind older work: with the chain left to the executor's FIFO queue, a queue that fell behind (the first ticks'
first-call costs, a stall) stayed behind at ~75 % load and the watchdogs tripped on "lost" messages that were only
queued (reports/realtime/NOTES-rtwarm-2026-12-22.md). A chain longer than the period makes the next tick late. The recorder stays in the harness's
process, on the other CPU, fed by DDS: off the loop. Lockstep is not composed (the launcher refuses it): a
lockstep graph is the processes' round trip by design.
"""
from __future__ import annotations

import gc
import signal
import sys
import threading

from clamp_io import runtime
from clamp_io.lifecycle import CONTAINER_NODE
from clamp_io.schedule import TICK_CHAIN

# real time: one OS process per node ('processes'), or the four loop nodes in this one process ('composed').
# Lockstep and runs with injected faults (a fault kills a node's own process) are 'processes'.
DESIGNS = ('processes', 'composed')
# the default of `clamp launch --mode realtime` without faults: composed, measured better interleaved on the 2-core
# host (reports/realtime/design-comparison-2026-12-22.txt: benchmarks/realtime_runs.py --design processes,composed)
REALTIME_DESIGN = 'composed'


def build_nodes():
    """The four loop nodes, the rack without its own clock thread (the loop's thread runs its ticks)."""
    from clamp_controller.node import ControllerNode  # noqa: PLC0415
    from clamp_io.node import IoRackNode  # noqa: PLC0415
    from clamp_plant.node import PlantNode  # noqa: PLC0415
    from clamp_reference.node import ReferenceNode  # noqa: PLC0415
    rack = IoRackNode(own_clock=False)
    return rack, [rack, PlantNode(), ReferenceNode(), ControllerNode()]


def spin_composed(executor, rack, nodes, keep_going) -> None:
    """The composed loop: the rack's tick when due and right after it the tick's chain in causal order
    (schedule.TICK_CHAIN through runtime.take_chain), else the executor's next callback (waiting at most until the
    tick): clamp_io.runtime.spin, the loop every node process runs."""
    runtime.spin(executor, keep_going, rack, runtime.chain_links(nodes, TICK_CHAIN))


def main(args=None) -> int:
    """init, the four nodes, the composed loop until SIGINT/SIGTERM, then every node stopped and destroyed (as
    endpoints.run_node does for one node); bad parameters: one line, exit 2."""
    import rclpy  # noqa: PLC0415
    from rclpy.exceptions import ParameterException  # noqa: PLC0415
    from rclpy.executors import ExternalShutdownException  # noqa: PLC0415
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415

    stop = threading.Event()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    nodes = []
    try:
        rack, nodes = build_nodes()
        if bool(rack.get_parameter('use_sim_time').value):
            print('container: the composed loop runs in real time only (use_sim_time:=false)', file=sys.stderr)
            return 2
        gc.collect()
        gc.freeze()
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415
        executor = EventsExecutor()
        for node in nodes:
            executor.add_node(node)
        # started by hand (`ros2 run clamp_harness container`): its priority and CPU where the host allows; after
        # the scenario, on_done 'exit' ends it once every node may leave (clamp_io.lifecycle)
        runtime.realtime_setup(CONTAINER_NODE, rack.done_watch.values, False, rack.get_logger())
        watches = [n.done_watch for n in nodes]
        spin_composed(executor, rack, nodes, lambda: rclpy.ok() and not stop.is_set()
                      and not all(w.finished for w in watches))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise
    except (ValueError, ParameterException) as exc:
        print(f'container: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        for node in nodes:
            if hasattr(node, 'stop'):
                node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
