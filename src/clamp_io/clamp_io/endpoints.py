"""Publishers and subscriptions of the project's nodes (rclpy; imported by the thin nodes only).

Same signatures as Node.create_publisher / create_subscription, but without rclpy's default QoS event
handlers: each of those is a waitable that the executor adds to its wait set on every spin iteration, and
at 1 kHz that bookkeeping dominated the nodes' CPU time (profiled: 16 handlers per io_rack iteration).
The default handlers only log incompatible-QoS warnings; every QoS here comes from the one topic table
(clamp_io.topics), so publishers and subscribers cannot be incompatible.
"""
from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks


def create_publisher(node, msg_type, name: str, qos):
    return node.create_publisher(msg_type, name, qos,
                                 event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


def create_subscription(node, msg_type, name: str, callback, qos, raw: bool = False):
    return node.create_subscription(msg_type, name, callback, qos, raw=raw,
                                    event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))


def publisher(node, msg_type, topic):
    """A publisher for a row of the topic table (clamp_io.topics): its name and QoS profile."""
    from clamp_io.topics import qos_profile
    return create_publisher(node, msg_type, topic.name, qos_profile(topic.qos))


def subscription(node, msg_type, topic, callback):
    """A subscription for a row of the topic table (clamp_io.topics): its name and QoS profile."""
    from clamp_io.topics import qos_profile
    return create_subscription(node, msg_type, topic.name, callback, qos_profile(topic.qos))


def run_node(node_factory, name: str, args=None) -> int:
    """The `main()` of every node of the project (ros2/demos style): init, spin, destroy, try_shutdown.

    Bad input (a ValueError from a package's parameter table or core, or rclpy's ParameterException) is one
    clear line on stderr naming the offending parameter and exit code 2; Ctrl-C / external shutdown end
    the node normally (exit 0).

    Executor: rclpy's C++ EventsExecutor (measured here: lockstep 600-725 ticks/s against ~300 with the
    SingleThreadedExecutor, whose wait-set rebuild per callback dominated the nodes' CPU; real time: the
    rack's timer misses ~2 % of its ticks instead of 7-27 %). It is driven with spin_once, as its spin()
    did not return on shutdown in this rclpy build. CLAMP_EXECUTOR=single selects rclpy.spin.
    """
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    import gc
    import os
    rclpy.init(args=args)
    node = None
    try:
        node = node_factory()
        # everything built so far lives for the whole run: move it out of the cyclic collector's reach so
        # a full collection cannot pause the 1 kHz loop for milliseconds
        gc.collect()
        gc.freeze()
        if os.environ.get('CLAMP_EXECUTOR', 'events') == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
            executor.add_node(node)
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:
        print(f'{name}: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
