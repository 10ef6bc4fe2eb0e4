"""The gap batch runner: input order, one error entry per bad file or dead worker, progress,
the process pool and a Dask cluster on loopback giving the same entries; the calibration cache.

The diagnosis here is a stand-in with diagnose_path's signature (module level, so worker
processes import it by name): a trial file's text says what it is, `EFFECT [SECONDS]` for a
trial whose verdict is EFFECT after SECONDS of work, `bad` for a file the reader refuses,
`crash` for one that takes its worker process down (os._exit, as a native crash would), `kill`
for one whose worker is killed (SIGKILL, as the out-of-memory killer does).
"""
import contextlib
import dataclasses
import io
import json
import os
import re
import signal
import sys
import time
import types

import numpy as np
import pytest

from lancelet_ros.cli.main import main
from lancelet_ros.gap import batch, cache


def fake_diagnose(paths, vehicle, options):
    """diagnose_path's stand-in; the entry echoes the vehicle and seed it was given."""
    effects = []
    for p in paths:
        with open(p) as f:
            text = f.read().split()
        if text[0] == 'crash':
            os._exit(3)
        if text[0] == 'kill':
            os.kill(os.getpid(), signal.SIGKILL)
        if text[0] == 'bad':
            raise ValueError(f'{p}: no column `depth` (columns: t, cmd_thr1)')
        if text[0] == 'bug':
            return {}['verdict']   # a KeyError: a bug in the diagnosis, not a bad file
        if len(text) > 1:
            time.sleep(float(text[1]))
        effects.append(text[0])
    return {'trial': paths[0] if len(paths) == 1 else list(paths),
            'verdict': {'effect': '+'.join(effects), 'target': None, 'params': {},
                        'confidence': 0.9, 'gap_before': 1.0, 'gap_after': 0.1,
                        'shrink': 0.9},
            'vehicle': vehicle, 'seed': options['seed'], 'pid': os.getpid()}


def _trials(folder, texts):
    paths = []
    for i, text in enumerate(texts):
        p = os.path.join(folder, f'trial_{i:02d}.csv')
        with open(p, 'w') as f:
            f.write(text)
        paths.append(p)
    return paths


def _without_pid(entries):
    return [{k: v for k, v in e.items() if k != 'pid'} for e in entries]


OPTIONS = {'seed': 7}
# the first trial is the slowest: in a pool it finishes last but must come back first
MIXED = ['buoyancy_offset 0.4', 'none', 'bad', 'thrust_loss 0.1', 'none']


def _check_mixed(entries, paths):
    assert [e['trial'] for e in entries] == paths
    verdicts = [e['verdict']['effect'] if 'verdict' in e else 'error' for e in entries]
    assert verdicts == ['buoyancy_offset', 'none', 'error', 'thrust_loss', 'none']
    assert paths[2] in entries[2]['error'] and 'no column `depth`' in entries[2]['error']
    assert all(e['vehicle'] == 'veh.yaml' and e['seed'] == 7 for e in entries if 'verdict' in e)


# ---- trial files ---------------------------------------------------------------------------

def test_folders_expand_sorted_recursively_as_the_reader_reads_a_folder(tmp_path):
    (tmp_path / 'b').mkdir()
    (tmp_path / 'a' / 'sim').mkdir(parents=True)
    for name in ('b/run_2.csv', 'b/run_10.csv', 'b/truth.csv', 'b/notes.md',
                 'a/sim/trial.mcap', 'a/sim/trial.csv', 'a/sim/truth.csv', 'a/z.csv'):
        (tmp_path / name).write_text('x')
    single = tmp_path / 'b' / 'notes.md'
    files = batch.trial_files([str(tmp_path), str(single)])
    rel = [os.path.relpath(f, tmp_path) for f in files]
    # not the truth, and a lancelet sim run once (its trial.csv, as trials.reader reads it)
    assert rel == ['a/z.csv', 'a/sim/trial.csv', 'b/run_10.csv', 'b/run_2.csv', 'b/notes.md']


def test_a_missing_path_or_an_empty_folder_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match='reference not found: .*nope'):
        batch.trial_files([str(tmp_path / 'nope')], what='reference')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileNotFoundError, match='empty holds no trial file'):
        batch.trial_files([str(tmp_path / 'empty')])


def test_units_are_files_alone_or_one_group():
    assert batch.units_of(['a', 'b']) == [['a'], ['b']]
    assert batch.units_of(['a', 'b'], group=True) == [['a', 'b']]


# ---- in this process -----------------------------------------------------------------------

def test_in_process_a_bad_file_is_one_error_entry_and_the_batch_goes_on(tmp_path):
    paths = _trials(tmp_path, MIXED + ['bug'])
    entries = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, fn=fake_diagnose)
    _check_mixed(entries[:5], paths[:5])
    # a bug is reported with its type and line, so it is not mistaken for a bad file
    assert entries[5]['trial'] == paths[5]
    assert 'KeyError' in entries[5]['error'] and 'test_gap_batch.py:' in entries[5]['error']
    assert {e.get('pid', os.getpid()) for e in entries} == {os.getpid()}


def test_a_group_is_one_entry_naming_all_its_files(tmp_path):
    paths = _trials(tmp_path, ['none', 'none'])
    [entry] = batch.run(batch.units_of(paths, group=True), 'veh.yaml', OPTIONS,
                        fn=fake_diagnose)
    assert entry['trial'] == paths and entry['verdict']['effect'] == 'none+none'
    paths.append(str(tmp_path / 'gone.csv'))
    [entry] = batch.run([paths], 'veh.yaml', OPTIONS, fn=fake_diagnose)
    assert entry['trial'] == paths and 'gone.csv' in entry['error']


def test_progress_lines_show_done_left_rate_and_verdict_counts(tmp_path):
    paths = _trials(tmp_path, MIXED)
    lines = []
    batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, fn=fake_diagnose,
              progress=lines.append)
    assert len(lines) == 5
    assert lines[0].startswith('gap diagnose: 1/5 done, 4 left, ')
    assert 'trials/s' in lines[0] and 's to go' in lines[0]
    assert 'last: trial_00.csv -> buoyancy_offset' in lines[0]
    assert lines[-1].startswith('gap diagnose: 5/5 done, 0 left, ')
    assert 'to go' not in lines[-1]
    assert '| none 2, buoyancy_offset 1, error 1, thrust_loss 1 |' in lines[-1]


def test_bad_jobs_are_named():
    for jobs in (0, -1, 1.5, True):
        with pytest.raises(batch.BatchError, match=f'jobs must be .*got {jobs!r}'):
            batch.run([['a']], 'veh.yaml', OPTIONS, jobs=jobs, fn=fake_diagnose)


def test_the_default_diagnosis_is_gap_diagnose():
    diagnose = pytest.importorskip('lancelet_ros.gap.diagnose')
    assert batch._resolve(None) is diagnose.diagnose_path


# ---- a process pool ------------------------------------------------------------------------

def test_a_pool_gives_the_in_process_entries_in_input_order(tmp_path):
    paths = _trials(tmp_path, MIXED)
    here = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, fn=fake_diagnose)
    pooled = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, jobs=2, fn=fake_diagnose)
    _check_mixed(pooled, paths)
    assert _without_pid(pooled) == _without_pid(here)
    pids = {e['pid'] for e in pooled if 'pid' in e}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


WORKER_THREADS_SCRIPT = '''
import json
import numba                      # at the top, as a user's script would: the forkserver has it
from lancelet_ros.gap import batch

def threads(paths, vehicle, options):
    # a kernel compiled in the worker (a cold numba cache: the first run after an install or
    # an edit), which makes numba read its settings from the environment again
    twice = numba.njit(lambda x: 2 * x)
    return {'trial': paths[0], 'threads': numba.get_num_threads(), 'twice': twice(21)}

if __name__ == '__main__':
    entries = batch.run([['a'], ['b'], ['c']], 'veh.yaml', None, jobs=2, fn=threads)
    print(json.dumps([[e.get('threads', e.get('error')), e.get('twice')] for e in entries]))
'''


def test_pool_workers_share_the_cores_when_the_caller_imported_numba_first(tmp_path):
    # each of N workers runs its kernels on cpu_count / N threads, whatever the process that
    # started the pool had imported (two workers on every core each ran 2.5 times slower),
    # and compiles kernels there (seen: with the thread count set in the environment after
    # numba's import, every compilation in a worker raised 'Cannot set NUMBA_NUM_THREADS to
    # a different value once the threads have been launched', so a cold cache made every
    # reference check of a calibration an error entry)
    import subprocess
    script = tmp_path / 'user_script.py'
    script.write_text(WORKER_THREADS_SCRIPT)
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_NUM_THREADS'}
    env['PYTHONPATH'] = os.pathsep.join(p for p in [os.getcwd(), env.get('PYTHONPATH')] if p)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         env=env, timeout=120, check=True)
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    assert counts == [[max(1, (os.cpu_count() or 1) // 2), 42]] * 3


UNGUARDED_SCRIPT = '''
from lancelet_ros.gap import batch

def verdict(paths, vehicle, options):
    return {'trial': paths[0], 'verdict': {'effect': 'none'}}

# no `if __name__ == '__main__':`: every worker runs this again while it starts, and dies
print(batch.run([['a'], ['b'], ['c'], ['d']], 'veh.yaml', None, jobs=2, fn=verdict))
'''


def test_workers_that_die_before_they_start_stop_the_batch_with_why(tmp_path):
    # seen: a calibration script without a __main__ guard; each unit was tried in the pool
    # and then alone, each worker dying while it started, for minutes, and every unit came
    # back an error entry that said only 'died (exit code 1)'
    import subprocess
    script = tmp_path / 'unguarded.py'
    script.write_text(UNGUARDED_SCRIPT)
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in [os.getcwd(), env.get('PYTHONPATH')] if p)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         env=env, timeout=300, check=False)
    assert out.returncode != 0 and 'error' not in out.stdout
    why = [line for line in out.stderr.splitlines() if line.startswith('lancelet_ros.')]
    assert len(why) == 1 and why[0].startswith(
        'lancelet_ros.gap.batch.BatchError: the 2 worker processes died before they started')
    assert "if __name__ ==" in why[0]


def test_a_worker_that_dies_is_one_error_entry_and_the_others_come_back(tmp_path):
    paths = _trials(tmp_path, ['none 0.2', 'crash', 'buoyancy_offset', 'none', 'crash'])
    lines = []
    entries = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, jobs=2, fn=fake_diagnose,
                        progress=lines.append)
    assert [e['trial'] for e in entries] == paths
    for i in (1, 4):
        assert set(entries[i]) == {'trial', 'error'}
        assert paths[i] in entries[i]['error']
        assert 'worker process diagnosing it died (exit code 3)' in entries[i]['error']
    assert [entries[i]['verdict']['effect'] for i in (0, 2, 3)] == [
        'none', 'buoyancy_offset', 'none']
    assert len(lines) == 5 and lines[-1].startswith('gap diagnose: 5/5 done, 0 left')
    assert 'error 2' in lines[-1]


def test_a_worker_killed_by_a_signal_says_which(tmp_path):
    paths = _trials(tmp_path, ['kill', 'none'])
    entries = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, jobs=2, fn=fake_diagnose)
    assert entries[0]['error'] == (f'{paths[0]}: the worker process diagnosing it died (killed '
                                   'by SIGKILL (often the out-of-memory killer)), also when run '
                                   'alone')
    assert entries[1]['verdict']['effect'] == 'none'


# ---- a Dask cluster on loopback ------------------------------------------------------------

@pytest.fixture(scope='module')
def dask_scheduler():
    """A LocalCluster of 2 worker processes on 127.0.0.1 (its http server on a free loopback port); a worker whose task
    kills it twice marks that task failed (allowed-failures 1, the default is 3)."""
    dask = pytest.importorskip('dask')
    distributed = pytest.importorskip('distributed')
    with dask.config.set({'distributed.scheduler.allowed-failures': 1}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           host='127.0.0.1', dashboard_address=':0',
                                           protocol='tcp')
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_dask_gives_the_pool_entries_in_input_order(tmp_path, dask_scheduler):
    assert dask_scheduler.startswith('tcp://127.0.0.1:')
    paths = _trials(tmp_path, MIXED)
    lines = []
    pooled = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, jobs=2, fn=fake_diagnose)
    dasked = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, scheduler=dask_scheduler,
                       fn=fake_diagnose, progress=lines.append)
    _check_mixed(dasked, paths)
    assert _without_pid(dasked) == _without_pid(pooled)
    assert os.getpid() not in {e['pid'] for e in dasked if 'pid' in e}
    assert len(lines) == 5 and lines[-1].startswith('gap diagnose: 5/5 done, 0 left')


def test_a_dask_worker_that_dies_is_one_error_entry(tmp_path, dask_scheduler):
    paths = _trials(tmp_path, ['none', 'crash', 'buoyancy_offset', 'none'])
    entries = batch.run(batch.units_of(paths), 'veh.yaml', OPTIONS, scheduler=dask_scheduler,
                        fn=fake_diagnose)
    assert [e['trial'] for e in entries] == paths
    assert set(entries[1]) == {'trial', 'error'} and paths[1] in entries[1]['error']
    assert 'Dask worker running it died' in entries[1]['error']
    assert [entries[i]['verdict']['effect'] for i in (0, 2, 3)] == [
        'none', 'buoyancy_offset', 'none']


def test_no_scheduler_at_the_address_is_named(monkeypatch):
    pytest.importorskip('distributed')
    monkeypatch.setattr(batch, 'CONNECT_TIMEOUT', 1.0)
    with pytest.raises(batch.BatchError, match='cannot reach the Dask scheduler at '
                                               'tcp://127.0.0.1:9'):
        batch.run([['a']], 'veh.yaml', OPTIONS, scheduler='tcp://127.0.0.1:9',
                  fn=fake_diagnose)


# ---- the document --------------------------------------------------------------------------

def test_the_document_counts_verdicts_and_errors_and_is_strict_json():
    entries = [{'trial': 'a', 'verdict': {'effect': 'none'}},
               {'trial': 'b', 'error': 'b: truncated'},
               {'trial': 'c', 'verdict': {'effect': 'none'},
                'series': {'t': np.array([0.0, 0.1]), 'x': [np.float64(1.5), float('nan')]}}]
    doc = batch.plain(batch.document('veh.yaml', None, entries, 2.5))
    assert doc['summary'] == {'verdicts': {'none': 2}, 'errors': 1, 'seconds': 2.5}
    text = json.dumps(doc, allow_nan=False)
    assert json.loads(text)['trials'][2]['series'] == {'t': [0.0, 0.1], 'x': [1.5, None]}


# ---- the calibration cache -----------------------------------------------------------------

class FakeCalibrate:
    """calibrate's stand-in: counts its calls, 'calibrates' mass.buoyancy_offset."""

    def __init__(self):
        self.calls = 0

    def __call__(self, vehicle, references, column_map, jobs):
        self.calls += 1
        return ({'mass': {'buoyancy_offset': 0.25 * len(references)}},
                {'seconds': 1.5, 'references': len(references), 'rms': np.float64(0.02)})



def test_a_second_calibration_comes_from_the_cache_until_a_reference_changes(tmp_path,
                                                                             monkeypatch):
    monkeypatch.setenv('LANCELET_CACHE_DIR', str(tmp_path / 'cache'))
    vehicle = tmp_path / 'veh.yaml'
    vehicle.write_text('mass: {m: 1.0}\n')
    refs = _trials(tmp_path, ['none', 'none'])
    calibrate = FakeCalibrate()
    doc, info, hit = cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)
    assert (calibrate.calls, hit) == (1, None)
    assert doc == {'mass': {'buoyancy_offset': 0.5}} and info['rms'] == 0.02
    again = cache.calibrate_cached(str(vehicle), refs, None, 2, fn=calibrate)
    assert calibrate.calls == 1 and again[:2] == (doc, info)
    assert again[2].startswith(str(tmp_path / 'cache' / 'calibration'))
    assert again[2].endswith('.yaml') and os.path.isfile(again[2])
    # a changed reference, vehicle or column map is a new calibration
    with open(refs[1], 'a') as f:
        f.write(' ')
    cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)
    assert calibrate.calls == 2
    vehicle.write_text('mass: {m: 1.1}\n')
    cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)
    assert calibrate.calls == 3
    column_map = tmp_path / 'map.yaml'
    column_map.write_text('t: time\n')
    cache.calibrate_cached(str(vehicle), refs, str(column_map), 1, fn=calibrate)
    assert calibrate.calls == 4
    # fewer references is another calibration too
    cache.calibrate_cached(str(vehicle), refs[:1], str(column_map), 1, fn=calibrate)
    assert calibrate.calls == 5


def test_a_damaged_cache_file_is_calibrated_again(tmp_path, monkeypatch):
    monkeypatch.setenv('LANCELET_CACHE_DIR', str(tmp_path / 'cache'))
    vehicle = tmp_path / 'veh.yaml'
    vehicle.write_text('mass: {m: 1.0}\n')
    refs = _trials(tmp_path, ['none'])
    calibrate = FakeCalibrate()
    cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)
    path = cache.cache_file(str(vehicle), refs, None, calibrate)
    with open(path, 'w') as f:
        f.write('calibration: [unclosed\n')
    doc, _, hit = cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)
    assert calibrate.calls == 2 and hit is None and doc['mass']['buoyancy_offset'] == 0.25
    assert cache.calibrate_cached(str(vehicle), refs, None, 1, fn=calibrate)[2] == path


def test_the_cache_folder_is_named_by_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv('LANCELET_CACHE_DIR', str(tmp_path / 'c'))
    assert cache.cache_dir() == str(tmp_path / 'c')
    monkeypatch.delenv('LANCELET_CACHE_DIR')
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    assert cache.cache_dir() == str(tmp_path / 'xdg' / 'lancelet_ros')


# ---- lancelet gap diagnose -----------------------------------------------------------------

@dataclasses.dataclass
class FakeOptions:
    column_map: str | None = None
    group: bool = False
    calibration: dict | None = None
    seed: int = 7


def cli_diagnose(paths, vehicle, options):
    """fake_diagnose through the CLI: also says which calibration and map it was given."""
    entry = fake_diagnose(paths, vehicle, {'seed': options.seed})
    entry.update(calibration=options.calibration, column_map=options.column_map)
    return entry


@pytest.fixture
def cli(monkeypatch, tmp_path):
    """`lancelet gap ...` with the stand-in diagnosis and calibration; returns run(argv) ->
    (exit status, stdout, stderr) and the stand-in calibrate."""
    calibrate = FakeCalibrate()
    diagnose = types.ModuleType('lancelet_ros.gap.diagnose')
    diagnose.DiagnoseOptions, diagnose.diagnose_path = FakeOptions, cli_diagnose
    calibration = types.ModuleType('lancelet_ros.gap.calibrate')
    calibration.calibrate = calibrate
    calibration.options_from = lambda info, **kwargs: FakeOptions(**kwargs)
    monkeypatch.setitem(sys.modules, 'lancelet_ros.gap.diagnose', diagnose)
    monkeypatch.setitem(sys.modules, 'lancelet_ros.gap.calibrate', calibration)
    monkeypatch.setenv('LANCELET_CACHE_DIR', str(tmp_path / 'cache'))

    def run(*argv):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(['gap', 'diagnose', '--vehicle', 'lancelet_4jet', *argv])
        return status, out.getvalue(), err.getvalue()

    run.calibrate = calibrate
    return run


def test_cli_diagnoses_each_trial_reports_and_exits_1_when_one_failed(cli, tmp_path):
    paths = _trials(tmp_path, ['buoyancy_offset', 'bad', 'none'])
    out = tmp_path / 'out'
    status, stdout, stderr = cli('--trial', str(tmp_path), '--out', str(out),
                                 '--json', str(tmp_path / 'd.json'))
    assert status == 1
    lines = stdout.splitlines()
    assert lines[0].startswith('trial_00.csv: buoyancy_offset')
    assert lines[1] == f'trial_01.csv: error: {paths[1]}: no column `depth` (columns: t, cmd_thr1)'
    assert lines[2].startswith('trial_02.csv: none')
    assert re.match(r'3 diagnosed in [0-9.]+ s: buoyancy_offset 1, none 1; 1 error\(s\)$',
                    lines[3])
    assert '1 of 3 could not be diagnosed' in stderr
    assert 'gap diagnose: 3/3 done, 0 left' in stderr
    doc = json.loads((out / 'diagnosis.json').read_text())
    assert doc == json.loads((tmp_path / 'd.json').read_text())
    assert [e['trial'] for e in doc['trials']] == paths
    assert doc['vehicle'].endswith('config/vehicles/lancelet_4jet.yaml')
    assert doc['calibration'] is None and doc['trials'][0]['calibration'] is None
    assert doc['summary']['verdicts'] == {'buoyancy_offset': 1, 'none': 1}
    assert doc['summary']['errors'] == 1
    assert (out / 'report.md').is_file() and (out / 'report.html').is_file()
    assert 'no column `depth`' in (out / 'report.md').read_text()


def test_cli_exits_0_when_all_were_diagnosed_and_groups_with_group(cli, tmp_path):
    paths = _trials(tmp_path, ['none', 'none'])
    status, stdout, _ = cli('--trial', paths[0], '--trial', paths[1], '--group',
                            '--out', str(tmp_path / 'out'))
    assert status == 0
    assert stdout.splitlines()[0].startswith('2 trials (trial_00.csv, ...): none+none')
    doc = json.loads((tmp_path / 'out' / 'diagnosis.json').read_text())
    assert [e['trial'] for e in doc['trials']] == [paths]


def test_cli_calibrates_once_on_the_references_and_hands_the_result_on(cli, tmp_path):
    refs = tmp_path / 'refs'
    refs.mkdir()
    _trials(refs, ['none', 'none', 'none'])
    trial = _trials(tmp_path, ['buoyancy_offset'])[0]
    args = ('--trial', trial, '--reference', str(refs), '--out', str(tmp_path / 'out'))
    status, _, stderr = cli(*args)
    assert status == 0 and cli.calibrate.calls == 1
    assert 'calibrating on 3 reference trial(s)' in stderr
    doc = json.loads((tmp_path / 'out' / 'diagnosis.json').read_text())
    assert doc['trials'][0]['calibration'] == {'mass': {'buoyancy_offset': 0.75}}
    assert doc['calibration']['cached'] is False and len(doc['calibration']['references']) == 3
    status, _, stderr = cli(*args)
    assert status == 0 and cli.calibrate.calls == 1
    assert 'calibration from the cache' in stderr and 'calibrating' not in stderr
    doc = json.loads((tmp_path / 'out' / 'diagnosis.json').read_text())
    assert doc['calibration']['cached'] is True
    assert doc['trials'][0]['calibration'] == {'mass': {'buoyancy_offset': 0.75}}
    cli(*args, '--no-cache')
    assert cli.calibrate.calls == 2


def test_cli_passes_the_column_map_file_on(cli, tmp_path):
    trial = _trials(tmp_path, ['none'])[0]
    status, _, _ = cli('--trial', trial, '--map', 'haizhe', '--out', str(tmp_path / 'out'))
    doc = json.loads((tmp_path / 'out' / 'diagnosis.json').read_text())
    assert status == 0 and doc['trials'][0]['column_map'].endswith('config/trials/haizhe.yaml')


@pytest.mark.parametrize('argv, message', [
    (['--trial', 'NOPE.csv'], 'trial not found: NOPE.csv'),
    (['--trial', '{trial}', '--jobs', '0'], '--jobs must be >= 1, got 0'),
    (['--trial', '{trial}', '--map', 'no_such_map'], 'no_such_map'),
    (['--trial', '{trial}', '--reference', 'NOREF'], 'reference not found: NOREF'),
])
def test_cli_bad_arguments_exit_2_naming_the_value(cli, tmp_path, argv, message):
    trial = _trials(tmp_path, ['none'])[0]
    argv = [a.replace('{trial}', trial) for a in argv]
    status, stdout, stderr = cli(*argv, '--out', str(tmp_path / 'out'))
    assert status == 2 and message in stderr and stdout == ''
    assert not (tmp_path / 'out').exists()


def test_cli_bench_hands_cases_seed_jobs_and_progress_on_and_writes_the_scores(monkeypatch,
                                                                               tmp_path):
    withheld = pytest.importorskip('lancelet_ros.gap.withheld')
    calls = []

    def run_bench(cases, seed, jobs, progress):
        calls.append((cases, seed, jobs))
        progress('made case 1 of 3 (trial)')
        return {'cases': cases, 'top1': 2 / 3, 'false_alarm_rate': 0.0, 'errors': 0,
                'confusion': {'none': {'none': 1}}}

    monkeypatch.setattr(withheld, 'run_bench', run_bench)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(['gap', 'bench', '--cases', '3', '--seed', '5', '--jobs', '2',
                       '--json', str(tmp_path / 'b.json')])
    assert status == 0 and calls == [(3, 5, 2)]
    assert 'made case 1 of 3' in err.getvalue()
    assert json.loads(out.getvalue())['top1'] == pytest.approx(2 / 3)
    assert json.loads((tmp_path / 'b.json').read_text())['confusion'] == {'none': {'none': 1}}
    with contextlib.redirect_stderr(err):
        assert main(['gap', 'bench', '--cases', '0']) == 2
    assert '--cases must be >= 1, got 0' in err.getvalue()
