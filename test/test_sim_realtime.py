"""`lancelet sim --realtime` on a machine slower than the wall clock: the plant's step is made
slower than its period (from the start, or from mid-run) in a child process, and the run still
completes or stops on SIGTERM at once, writes every file and reports its overruns."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

# The child: lancelet sim with PlantNode.step sleeping SLEEP s once the plant has simulated
# SLOW_AFTER s (the plant steps every 5 ms, so a 7 ms sleep is a step slower than its period).
CHILD = '''
import sys, time
from lancelet_ros.nodes import plant_node
step = plant_node.PlantNode.step
def slow(self, t_ns, _step=step):
    if self.steps * self.dt >= {slow_after}:
        time.sleep({sleep})
    _step(self, t_ns)
plant_node.PlantNode.step = slow
from lancelet_ros.cli.main import main
sys.exit(main(sys.argv[1:]))
'''
FILES = ('trial.mcap', 'trial.csv', 'truth.csv', 'summary.json', 'plots.png')
TRUTH_RATE = 100.0     # Hz, truth/odom of lancelet_4jet


def _start(out, duration, slow_after, sleep=0.007):
    code = CHILD.format(slow_after=slow_after, sleep=sleep)
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.Popen([sys.executable, '-c', code, 'sim', '--realtime', '--duration',
                             str(duration), '--out', str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _finished(out):
    for name in FILES:
        assert (out / name).stat().st_size > 0, name
    with open(out / 'trial.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, 'trial.mcap not finished'
    names = {c.id: c.topic for c in summary.channels.values()}
    counts = {names[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    return json.loads((out / 'summary.json').read_text()), counts


def test_slow_realtime_run_completes_and_reports_its_overruns(tmp_path):
    proc = _start(tmp_path, duration=4, slow_after=0.0)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    s, counts = _finished(tmp_path)
    assert s['stopped_by'] == 'duration' and s['clock'] == 'wall'
    assert s['wall_s'] == pytest.approx(4.0, abs=0.5)
    # the plant's time kept up with the wall clock through the late steps: its truth covers
    # the whole run at its rate
    assert counts['/truth/odom'] == pytest.approx(s['wall_s'] * TRUTH_RATE, rel=0.15)
    plant = [tl for tl in s['timing']['nodes']['plant_node'] if tl['period_s'] == 0.005]
    assert plant and plant[0]['late_ticks'] > 0.3 * plant[0]['ticks']
    assert plant[0]['achieved_hz'] < 190.0
    assert s['overruns'] >= plant[0]['missed_ticks'] > 0
    assert s['worst_lateness_ms'] >= 5.0
    assert 'LATE' in err                    # the progress line said so


def test_sigterm_stops_a_run_that_turned_slow_at_once(tmp_path):
    proc = _start(tmp_path, duration=120, slow_after=1.0)
    try:
        deadline = time.monotonic() + 180
        late = None
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            if line.startswith('sim ') and 'LATE' in line:
                late = line
                break
        assert late, 'no progress line reported late ticks'
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    s, _ = _finished(tmp_path)
    assert s['stopped_by'] == 'SIGTERM' and s['mission']['result'] == 'interrupted'
    assert s['ticks_after_stop'] <= 2       # within a period or two of the signal
    assert s['sim_s'] < 60.0
    assert s['overruns'] > 0
