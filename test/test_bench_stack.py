"""The middleware floor of `lancelet bench stack`: the stack's own message mix, replayed
through a mirror of its entities, is what the floor's subscriptions take."""
import collections
import os

from lancelet_ros.bench.stack import HOLD_MISSION, Floor, MachineLoad, capture_mix

from lancelet_ros.nodes.graph import Graph
from lancelet_ros.nodes.stack import STACK_TOPICS, build_stack


def _entities(nodes):
    """Per node: publishers (topic, type), subscriptions (topic, type, raw), timer periods."""
    return [(sorted((p.topic_name, p.msg_type.__name__) for p in n.publishers
                    if p.topic_name not in ('/parameter_events', '/rosout')),
             sorted((s.topic_name, s.msg_type.__name__, s.raw) for s in n.subscriptions),
             sorted((t.timer_period_ns, t.is_canceled()) for t in n.timers)) for n in nodes]


def test_floor_replays_the_stacks_messages_through_a_mirror_of_its_entities(tmp_path):
    mission = tmp_path / 'hold.yaml'
    mission.write_text(HOLD_MISSION)
    with Graph() as g:
        stack = build_stack(g, mission=str(mission), record=str(tmp_path / 'r.mcap'))
        g.run(2.0)
        mix = capture_mix(g, stack, 1.0)
        stack_entities = _entities(g.nodes)
        stack.close()
    assert mix['ticks'] == 200
    recorded = collections.Counter(topic for _, topic, _ in mix['messages'])
    # every topic of the stack but the graph's own /clock, at its rate: 100 Hz truth, 50 Hz duty
    assert set(recorded) == {'/' + t.lstrip('/') for t in STACK_TOPICS} - {'/clock'}
    assert recorded['/truth/odom'] == 100 and recorded['/motor/duty'] == 50
    with Graph() as fg:
        floor = Floor(fg, mix)
        taken = collections.Counter()
        recorder = next(n for n in fg.nodes if n.get_name() == 'recorder_floor')
        for sub in recorder.subscriptions:
            sub.callback = lambda data, topic=sub.topic_name: taken.update([topic])
        fg.run(1.0)
        d = floor.describe(200.0)
        # the floor's nodes have the stack's entities (the time sources' /clock subscriptions
        # gone in both: the graph sets their clocks), the graph's /clock on the first
        assert _entities(fg.nodes) == stack_entities
    assert taken == recorded + collections.Counter({'/clock': 200})
    assert d['messages_published_per_sim_s'] == sum(recorded.values()) + 200
    # the recorder takes each message once, the nodes some of them again
    assert d['messages_taken_per_sim_s'] > d['messages_published_per_sim_s'] > 1000


def test_machine_load_counts_other_processes_not_this_one():
    load = MachineLoad()
    x = 0
    for i in range(2_000_000):          # this process busy: not "other processes"
        x += i
    r = load.report()
    assert len(r['load_average']) == 3
    assert 0.0 <= r['other_processes_cpus'] <= os.cpu_count()
