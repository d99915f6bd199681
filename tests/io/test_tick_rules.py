"""The tick rules every node shares (clamp_io.schedule): the clock-to-tick conversion and the real-time due rule."""
from clamp_io.schedule import MeasurementTicks, clock_tick


def test_clock_tick_is_exact_in_integer_nanoseconds():
    period_ns = 1_000_000
    for k in (0, 1, 7, 999, 1000, 1001, 14_999, 123_456_789):
        ns = k * period_ns
        assert clock_tick(ns // 1_000_000_000, ns % 1_000_000_000, period_ns) == k
    assert clock_tick(0, 1_499_999, period_ns) == 1          # a stamp off the grid goes to the nearest tick
    assert clock_tick(0, 1_500_001, period_ns) == 2


def test_a_measurement_makes_the_next_tick_due_once_and_skipped_ticks_are_not_caught_up():
    due = MeasurementTicks()
    assert due.on_measurement_seq(0) == 1                     # M_0 arrived in period 0: tick 1 is due
    assert due.on_measurement_seq(1.0) == 2                   # seq as the float of a Float64MultiArray
    assert due.on_measurement_seq(1) is None                  # a duplicate: nothing new is due
    assert due.on_measurement_seq(5) == 6                     # a stall skipped M_2..M_4: only tick 6
    assert due.on_measurement_seq(3) is None                  # a late, older telegram computes nothing
    assert due.last_tick == 6


def test_the_first_measurement_starts_the_loop_wherever_it_comes():
    due = MeasurementTicks()
    assert due.on_measurement_seq(41) == 42


def test_each_node_waits_for_exactly_the_loop_links_of_the_topic_table():
    from clamp_io.topics import loop_links
    links = {n: ({t.name: k for t, k in loop_links(n)[0]}, {t.name: k for t, k in loop_links(n)[1]})
             for n in ('plant', 'io_rack', 'reference', 'controller')}
    assert links['io_rack'] == ({'/io/measurement': 2, '/io/valve': 1},
                                {'/plant/analog': 1, '/controller/command': 1})
    assert links['plant'] == ({'/plant/analog': 1}, {'/io/valve': 1})
    # the reference reads the controller's command too (its hold request: the stock replica's own hold trigger)
    assert links['reference'] == ({'/reference/setpoint': 1}, {'/io/measurement': 1, '/controller/command': 1})
    assert links['controller'] == ({'/controller/command': 2}, {'/io/measurement': 1, '/reference/setpoint': 1})


def test_a_link_is_waited_for_until_its_nodes_are_in_the_graph_and_every_endpoint_matched():
    from clamp_io.schedule import links_waiting
    # /io/measurement: the controller and the harness are in the graph, the reference not yet
    assert links_waiting([('/io/measurement', 2, 1, 2, 2)], []) == [
        '/io/measurement: 1 of 2 subscribers in the graph']
    # both nodes there, but one of the three readers not matched yet
    assert links_waiting([('/io/measurement', 2, 2, 2, 3)], []) == ['/io/measurement: 2 of 3 subscribers matched']
    assert links_waiting([], [('/plant/analog', 1, 0, 0, 0)]) == ['/plant/analog: 0 of 1 publishers in the graph']
    assert links_waiting([('/io/measurement', 2, 2, 3, 3)], [('/plant/analog', 1, 1, 1, 1)]) == []


def test_wall_clock_ticks_run_each_tick_once_at_its_time_and_skip_to_the_one_due_after_a_stall():
    from clamp_io.schedule import WallClockTicks
    ticks = WallClockTicks(t0_ns=1_000_000_000, period_ns=1_000_000, phase_ns=50_000)
    assert ticks.wake_ns() == 1_000_050_000
    assert ticks.due(1_000_049_999) is None                 # not yet
    assert ticks.due(1_000_060_000) == 0
    assert ticks.due(1_000_070_000) is None                 # tick 0 ran; tick 1 is due at 1.00105 s
    assert ticks.due(1_001_050_000) == 1
    assert ticks.due(1_004_500_000) == 4                    # woke 3.45 ms late: ticks 2 and 3 are skipped
    assert ticks.wake_ns() == 1_005_050_000
    assert abs(ticks.lateness_s(4, 1_004_500_000) - 0.5e-3) < 1e-12


def test_the_tick_chain_holds_every_loop_link_once_each_after_the_link_it_answers():
    from clamp_io.schedule import TICK_CHAIN
    from clamp_io.topics import LOOP_NODES, loop_links, topic
    inputs = sorted((n, t.name) for n in LOOP_NODES for t, _ in loop_links(n)[1])
    assert sorted(TICK_CHAIN) == inputs and len(set(TICK_CHAIN)) == len(TICK_CHAIN)
    # a message is taken after the message its publisher answers: the publisher of each link takes (one of) its own
    # inputs earlier in the chain, or it is the rack, whose tick starts the chain
    for i, (node, name) in enumerate(TICK_CHAIN):
        publisher = topic(name).publisher
        assert publisher == 'io_rack' or any(n == publisher for n, _ in TICK_CHAIN[:i]), (node, name)
    # the controller computes U_{k+1} from M_k and R_k: it takes the measurement before the reference's R_{k+1}
    assert TICK_CHAIN.index(('controller', '/io/measurement')) < TICK_CHAIN.index(('controller', '/reference/setpoint'))


def test_the_chains_behind_real_time_pile_up_when_slow_and_are_paid_back_by_the_slack():
    from clamp_io.schedule import WallClockTicks
    ticks = WallClockTicks(t0_ns=0, period_ns=1_000_000, phase_ns=50_000)
    assert ticks.due(60_000) == 0                            # tick 0 ran; tick 1 is due at 1.05 ms
    assert ticks.after_chain(700_000) == 0.0                 # ended 0.35 ms before tick 1: nothing behind
    assert ticks.after_chain(3_050_000) == 2.0               # a chain held 2 ms past tick 1's time
    assert ticks.due(3_060_000) == 3                         # ticks 1 and 2 skipped
    assert ticks.after_chain(3_550_000) == 1.5               # the next chain ended 0.5 ms before tick 4: paid back
    late = WallClockTicks(t0_ns=0, period_ns=1_000_000, phase_ns=50_000)
    behind = []
    now = 50_000
    for _ in range(6):                                       # a peer 2 ms a tick: 1 ms behind real time each tick
        k = late.due(now)
        now += 2_000_000
        behind.append(late.after_chain(now))
        assert k is not None
    assert behind == sorted(behind) and behind[-1] >= 5.0
