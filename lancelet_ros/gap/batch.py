"""Run the gap diagnosis over many trials: in this process, a process pool, or a Dask cluster.

    entries = run([[p] for p in trial_files(['trials/'])], 'lancelet_4jet.yaml', options,
                  jobs=2, progress=print)

`run` calls `diagnose_path(paths, vehicle, options)` (lancelet_ros.gap.diagnose, or the `fn`
given) once per unit (a list of trial files: one file, or a group diagnosed together) and
returns one JSON entry per unit, in input order, whatever order they finish in. A unit that
fails is one `{"trial": ..., "error": MESSAGE}` entry and the batch goes on: a bad file (the
reader's error, which names it), a bug in the diagnosis (its type, message and line), or a
worker process that dies under it (killed, out of memory, a crash in native code).

Where the work runs:
- `jobs=1`: here, one unit after another (a crash in native code ends this process too);
- `jobs=N`: a ProcessPoolExecutor of N forkserver (or spawn) workers, at most N units in flight
  so that when a worker dies the units it may have held are known; they are run again one at a
  time in a process of their own, and the one that dies again is the error entry (with its exit
  code or signal); the others give their results. Workers that die before any of them starts
  (a calling script without a `__main__` guard) are a BatchError at once;
- `scheduler=ADDRESS`: a Dask distributed cluster (`tcp://host:8786`). The workers need
  lancelet_ros installed and the trial and vehicle files at the same paths (a shared file
  system). The scheduler's own rule names a unit whose workers keep dying
  (`distributed.scheduler.allowed-failures`, 3 by default): that unit is one error entry.

Progress, when a `progress(line)` callable is given: one line per finished unit with units
done and left, the rate, the time to go, the verdict counts so far and the last verdict.
"""
from __future__ import annotations

import collections
import multiprocessing
import os
import signal
import sys
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from lancelet_ros.errors import InputError

# fn(paths, vehicle, options) -> entry: the signature of gap.diagnose.diagnose_path
DiagnoseFn = Callable[[list, str, Any], dict]
Progress = Callable[[str], None]

# The thread variables a pool worker sets (when unset) so N workers share the cores.
_THREAD_VARS = ('NUMBA_NUM_THREADS', 'OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS',
                'MKL_NUM_THREADS')
CONNECT_TIMEOUT = 20.0      # s, to reach a Dask scheduler


class BatchError(InputError):
    """A batch that cannot start (bad jobs, no scheduler at the address, pool workers that
    die before they start); names the value or the cause."""


def trial_files(paths: Iterable[str], what: str = 'trial') -> list[str]:
    """Files as given, folders expanded to the trial logs in them and in their subfolders.

    Each folder (walked in sorted order) gives the files the reader takes from a folder
    (trials.reader.read_trials: *.csv and *.mcap sorted by name, without `truth.csv` and
    without an X.mcap beside an X.csv, the same `lancelet sim` run twice). A path that does not
    exist, or a folder without trial files, raises FileNotFoundError naming it (`what` says
    which argument it was, e.g. 'reference').
    """
    from lancelet_ros.trials.reader import TRIAL_EXTENSIONS, _folder_trials
    out: list[str] = []
    for path in paths:
        if os.path.isfile(path):
            out.append(path)
            continue
        if not os.path.isdir(path):
            raise FileNotFoundError(f'{what} not found: {path}')
        found = []
        for root, dirs, _files in os.walk(path):
            dirs.sort()
            found += _folder_trials(root)
        if not found:
            raise FileNotFoundError(f'{what} folder {path} holds no trial file '
                                    f'(*{", *".join(TRIAL_EXTENSIONS)})')
        out += found
    return out


def units_of(paths: Sequence[str], group: bool = False) -> list[list[str]]:
    """The units of a batch: each file alone, or (`group`) all of them as one condition."""
    return [list(paths)] if group else [[p] for p in paths]


def unit_name(unit: Sequence[str]) -> str | list[str]:
    """The `trial` value of a unit's entry: its path, or the list of paths of a group."""
    return unit[0] if len(unit) == 1 else list(unit)


# ---- one unit, wherever it runs ------------------------------------------------------------

def _resolve(fn: DiagnoseFn | None) -> DiagnoseFn:
    if fn is not None:
        return fn
    from lancelet_ros.gap.diagnose import diagnose_path  # lazily: heavy, and the lead's module
    return diagnose_path


def error_entry(unit: Sequence[str], message: str) -> dict:
    """The entry of a unit that could not be diagnosed; the message names its file."""
    name = unit_name(unit)
    shown = name if isinstance(name, str) else ', '.join(name)
    if not any(p in message for p in unit):
        message = f'{shown}: {message}'
    return {'trial': name, 'error': message}


def _describe(exc: BaseException) -> str:
    """A bad input (ValueError, OSError) by its message; anything else, a bug, also by type
    and the line it came from."""
    if isinstance(exc, (ValueError, OSError)):
        return str(exc) or type(exc).__name__
    frames = traceback.extract_tb(exc.__traceback__)
    where = f' (at {os.path.basename(frames[-1].filename)}:{frames[-1].lineno})' if frames else ''
    return f'{type(exc).__name__}: {exc}{where}'


def diagnose_unit(fn: DiagnoseFn | None, unit: Sequence[str], vehicle: str,
                  options: Any) -> dict:
    """fn(unit, vehicle, options), or the unit's error entry; never raises an Exception."""
    try:
        entry = _resolve(fn)(list(unit), vehicle, options)
    except Exception as e:    # noqa: BLE001 - one bad unit must not end the batch
        return error_entry(unit, _describe(e))
    if not isinstance(entry, dict):
        return error_entry(unit, f'the diagnosis returned {type(entry).__name__}, not a dict')
    return entry


def _worker_init(threads: int, started: str | None = None) -> None:
    if started is not None:         # a file saying that the pool's workers got this far
        open(started, 'a').close()
    # a worker forked from a server that had numba imported already (the forkserver imports
    # the caller's __main__: a script that imports lancelet_ros.gap at its top) read its
    # thread count there, before any variable set here: its kernels then ran on every core
    # in every worker, and two workers diagnosed a Haizhe trial 2.5 times slower than one
    # process alone. Set the count for this thread, which runs every unit; and leave numba's
    # variable as it was when numba read it, since numba reads it again at every compilation
    # and refuses a new value once its threads run (a cold cache made every unit an error)
    numba = sys.modules.get('numba')
    for var in _THREAD_VARS:
        if not (var == 'NUMBA_NUM_THREADS' and numba is not None):
            os.environ.setdefault(var, str(threads))
    if numba is not None:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))


def _alone_main(conn, fn, unit, vehicle, options, threads) -> None:
    _worker_init(threads)
    conn.send(diagnose_unit(fn, unit, vehicle, options))
    conn.close()


def exit_description(code: int | None) -> str:
    """A process exit code in words: 'exit code 3', 'killed by SIGKILL (...)'."""
    if code is None:
        return 'no exit code'
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f'signal {-code}'
        hint = {'SIGKILL': ' (often the out-of-memory killer)',
                'SIGSEGV': ' (a crash in native code)'}.get(name, '')
        return f'killed by {name}{hint}'
    return f'exit code {code}'


# ---- progress ------------------------------------------------------------------------------

def verdict_of(entry: dict) -> str:
    """The verdict's effect name of an entry, 'error' for an error entry."""
    if 'error' in entry:
        return 'error'
    verdict = entry.get('verdict') or {}
    return str(verdict.get('effect', 'unknown'))


class Counter:
    """Units done, verdict counts and rate of a running batch; formats the progress line."""

    def __init__(self, total: int, label: str = 'gap diagnose'):
        self.total = total
        self.label = label
        self.done = 0
        self.verdicts: collections.Counter[str] = collections.Counter()
        self.t0 = time.perf_counter()

    def add(self, entry: dict) -> str:
        """Count a finished entry; returns the progress line."""
        self.done += 1
        self.verdicts[verdict_of(entry)] += 1
        return self.line(entry)

    def line(self, last: dict | None = None) -> str:
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f', about {left / rate:.0f} s to go' if rate > 0 and left else ''
        counts = ', '.join(f'{k} {n}' for k, n in sorted(self.verdicts.items(),
                                                          key=lambda kv: (-kv[1], kv[0])))
        text = (f'{self.label}: {self.done}/{self.total} done, {left} left, '
                f'{rate:.2f} trials/s{eta} | {counts}')
        if last is not None:
            name = last.get('trial')
            shown = (f'group of {len(name)}' if isinstance(name, list)
                     else os.path.basename(str(name)))
            text += f' | last: {shown} -> {verdict_of(last)}'
        return text


# ---- the batch -----------------------------------------------------------------------------

def run(units: Sequence[Sequence[str]], vehicle: str, options: Any = None, *, jobs: int = 1,
        scheduler: str | None = None, fn: DiagnoseFn | None = None,
        progress: Progress | None = None) -> list[dict]:
    """One entry per unit, in the order of `units` (see the module docstring).

    `jobs`: worker processes (1: this process); `scheduler`: a Dask scheduler address (then
    `jobs` is not used); `fn`: the diagnosis (default gap.diagnose.diagnose_path);
    `progress(line)`: called after each finished unit.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise BatchError(f'jobs must be a whole number >= 1, got {jobs!r}')
    units = [list(u) for u in units]
    for u in units:
        if not u or not all(isinstance(p, str) for p in u):
            raise BatchError(f'each unit must be a non-empty list of paths, got {u!r}')
    results: list[dict | None] = [None] * len(units)
    counter = Counter(len(units))

    def done(i: int, entry: dict) -> None:
        results[i] = entry
        line = counter.add(entry)
        if progress is not None:
            progress(line)

    if not units:
        return []
    if scheduler:
        _run_dask(units, vehicle, options, scheduler, fn, done)
    elif jobs == 1:
        for i, u in enumerate(units):
            done(i, diagnose_unit(fn, u, vehicle, options))
    else:
        _run_pool(units, vehicle, options, min(jobs, len(units)), fn, done)
    missing = [i for i, e in enumerate(results) if e is None]
    for i in missing:    # pragma: no cover - every path above calls done() once per unit
        results[i] = error_entry(units[i], 'no result came back for it')
    return results   # type: ignore[return-value]


def _context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context('forkserver' if 'forkserver' in methods else 'spawn')


def _run_pool(units, vehicle, options, jobs, fn, done) -> None:
    ctx = _context()
    threads = max(1, (os.cpu_count() or 1) // jobs)
    pending = collections.deque(range(len(units)))
    # a file every worker's initializer touches: a pool that broke before one of them got
    # there has workers that cannot start at all
    started = os.path.join(tempfile.gettempdir(), f'lancelet-batch-{uuid.uuid4().hex}.started')
    try:
        while pending:
            with ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_worker_init,
                                     initargs=(threads, started)) as pool:
                suspects = _pool_round(pool, units, vehicle, options, jobs, fn, done, pending)
            if suspects and not os.path.exists(started):
                # no worker lived to take a unit: each would die alone too, one after another
                raise BatchError(
                    f'the {jobs} worker processes died before they started (most often a '
                    'script whose work is not under `if __name__ == "__main__":`, which every '
                    'worker imports: see "Safe importing of main module" in the '
                    'multiprocessing docs); with jobs=1 the batch runs in this process')
            # A worker died: one of the suspects killed it, the others were cut off with it.
            # Each runs again alone, so a second death names its unit.
            for i in sorted(suspects):
                done(i, _run_alone(ctx, fn, units[i], vehicle, options, threads))
    finally:
        if os.path.exists(started):
            os.remove(started)


def _pool_round(pool, units, vehicle, options, jobs, fn, done, pending) -> list[int]:
    """Units from `pending` through the pool, at most `jobs` in flight, until none is left
    or the pool breaks; returns the units it held when it broke (the suspects)."""
    suspects = []
    in_flight = {}
    broken = False
    while in_flight or (pending and not broken):
        while pending and not broken and len(in_flight) < jobs:
            i = pending.popleft()
            try:
                f = pool.submit(diagnose_unit, fn, units[i], vehicle, options)
            except BrokenProcessPool:
                pending.appendleft(i)
                broken = True
                break
            in_flight[f] = i
        if not in_flight:
            break
        finished, _ = wait(in_flight, return_when=FIRST_COMPLETED)
        for f in finished:
            i = in_flight.pop(f)
            try:
                done(i, f.result())
            except BrokenProcessPool:
                suspects.append(i)
                broken = True
            except Exception as e:   # noqa: BLE001 - e.g. arguments that do not pickle
                done(i, error_entry(units[i], _describe(e)))
    return suspects


def _run_alone(ctx, fn, unit, vehicle, options, threads) -> dict:
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_alone_main, args=(send, fn, unit, vehicle, options, threads),
                       daemon=True)
    proc.start()
    send.close()
    try:
        entry = recv.recv()
    except EOFError:
        entry = None
    finally:
        recv.close()
        proc.join()
    if entry is None:
        return error_entry(unit, f'the worker process diagnosing it died '
                                 f'({exit_description(proc.exitcode)}), also when run alone')
    return entry


def _run_dask(units, vehicle, options, address, fn, done) -> None:
    try:
        from distributed import Client, as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker
    except ImportError as e:  # pragma: no cover - dask[distributed] is in requirements.txt
        raise BatchError(f'--scheduler {address} needs dask[distributed]: {e}') from None
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise BatchError(f'cannot reach the Dask scheduler at {address}: {e}') from None
    batch = uuid.uuid4().hex[:8]
    try:
        pending = collections.deque(range(len(units)))
        in_flight: dict = {}
        ready = as_completed(loop=client.loop)

        def capacity() -> int:
            # one unit per worker thread: a worker that dies holds one unit only
            return max(1, sum(client.nthreads().values()))

        def refill() -> None:
            room = capacity() - len(in_flight)
            while pending and room > 0:
                i = pending.popleft()
                f = client.submit(diagnose_unit, fn, units[i], vehicle, options,
                                  key=f'lancelet-gap-{batch}-{i}', pure=False)
                in_flight[f.key] = i
                ready.add(f)
                room -= 1

        refill()
        for f in ready:
            i = in_flight.pop(f.key)
            try:
                entry = f.result()
            except KilledWorker as e:
                entry = error_entry(units[i], f'the Dask worker running it died, and so did '
                                              f'{e.allowed_failures} more that ran it again '
                                              f'(killed, out of memory, or a crash in native '
                                              f'code)')
            except FutureCancelledError:
                entry = error_entry(units[i], f'cancelled: lost the Dask scheduler at '
                                              f'{address}')
            except Exception as e:   # noqa: BLE001 - e.g. a worker without lancelet_ros
                entry = error_entry(units[i], f'on the Dask cluster: {_describe(e)}')
            f.release()
            done(i, entry)
            refill()
    finally:
        client.close()


# ---- the document --------------------------------------------------------------------------

def summary(entries: Sequence[dict], seconds: float) -> dict:
    """{"verdicts": {EFFECT: count}, "errors": n, "seconds": s} of a batch's entries."""
    verdicts = collections.Counter(verdict_of(e) for e in entries if 'error' not in e)
    return {'verdicts': dict(sorted(verdicts.items())),
            'errors': sum('error' in e for e in entries), 'seconds': float(seconds)}


def document(vehicle: str, calibration: dict | None, entries: Sequence[dict],
             seconds: float) -> dict:
    """The whole diagnosis as one JSON-ready dict (the `--json` file)."""
    return {'vehicle': vehicle, 'calibration': calibration, 'trials': list(entries),
            'summary': summary(entries, seconds)}


def plain(obj: Any) -> Any:
    """`obj` with numpy scalars and arrays made JSON types and NaN/inf made None (strict JSON)."""
    import math
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if hasattr(obj, 'tolist'):          # numpy array or scalar
        return plain(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj
