"""The composed loop's tick chain (clamp_io.runtime.chain_links / take_chain): nodes of one process, one EventsExecutor.
Right after a publish, one pass over the chain takes the message and the message its callback publishes on a later
link (intra-process delivery within publish()), each handed to its callback once; the executor's own events for
them find nothing and call nothing; what the chain did not take, the executor delivers as before."""
import time

from std_msgs.msg import String


def _wait_matched(executor, *publishers, timeout_s=10.0):
    """Spin until every publisher has its subscriber (discovery, not a timed result)."""
    end = time.monotonic() + timeout_s
    while any(p.get_subscription_count() < 1 for p in publishers):
        assert time.monotonic() < end, 'the test nodes did not match'
        executor.spin_once(timeout_sec=0.01)


def test_one_pass_runs_the_chain_to_its_end_and_the_executor_calls_nothing_twice(ros):
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from clamp_io.runtime import chain_links, take_chain
    got = []
    source, middle, end = Node('chain_source'), Node('chain_middle'), Node('chain_end')
    pub_a = source.create_publisher(String, 'chain/a', 10)
    pub_b = middle.create_publisher(String, 'chain/b', 10)

    def on_a(msg):
        got.append(('middle', msg.data))
        pub_b.publish(String(data=msg.data + '>b'))        # the answer, on the next link of the chain
    middle.create_subscription(String, 'chain/a', on_a, 10)
    end.create_subscription(String, 'chain/b', lambda msg: got.append(('end', msg.data)), 10)
    executor = EventsExecutor()
    try:
        for node in (source, middle, end):
            executor.add_node(node)
        _wait_matched(executor, pub_a, pub_b)
        links = chain_links([source, middle, end], (('chain_end', '/chain/b'), ('chain_middle', '/chain/a'),
                                                    ('nobody', '/chain/a')))
        assert len(links) == 2                      # a link whose node is not in this process is left out
        chain = chain_links([middle, end], (('chain_middle', '/chain/a'), ('chain_end', '/chain/b')))

        pub_a.publish(String(data='k1'))
        assert take_chain(chain) == 2               # V_k taken, its answer taken in the same pass
        assert got == [('middle', 'k1'), ('end', 'k1>b')]
        assert take_chain(chain) == 0
        for _ in range(20):                         # the executor's events for the two messages: nothing to take
            executor.spin_once(timeout_sec=0.005)
        assert got == [('middle', 'k1'), ('end', 'k1>b')]

        pub_a.publish(String(data='k2'))            # not taken by the chain: the executor delivers it, once
        deadline = time.monotonic() + 10.0
        while len(got) < 4 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.005)
        assert got[2:] == [('middle', 'k2'), ('end', 'k2>b')]
    finally:
        executor.shutdown()
        for node in (source, middle, end):
            node.destroy_node()
