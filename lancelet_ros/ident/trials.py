"""Trial logs for identification: the project's one reader (lancelet_ros.trials.reader)."""
from __future__ import annotations

from collections.abc import Sequence

from lancelet_ros.trials.trial_csv import TrialLog


def read_trials(paths: Sequence[str], column_map=None) -> list[TrialLog]:
    """Trial logs of files and folders (trial CSV, `lancelet sim` MCAP, any CSV through a
    column map)."""
    from lancelet_ros.trials.reader import read_trials as read
    return read(list(paths), column_map)


def without_outliers(logs: list[TrialLog]) -> list[TrialLog]:
    """The logs with the single-sample outliers their reader reported interpolated over
    (fitting a spike would pull the fit); the reader's own warning says so in each log."""
    return [log.without_outliers() if getattr(log, 'outliers', None) else log
            for log in logs]
