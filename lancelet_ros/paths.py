"""Where the package's shared files (config/, the DBC, vehicle files) are, and reading them."""
import os

_REPO_CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config')


def config_dir() -> str:
    """config/ of the source tree when running from it, else share/lancelet_ros/config."""
    if os.path.isdir(_REPO_CONFIG):
        return _REPO_CONFIG
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('lancelet_ros'), 'config')
    except (ImportError, LookupError) as e:
        raise FileNotFoundError('cannot find lancelet_ros config/ (not in a source tree, '
                                'and the package is not in the ament index)') from e


def config_path(*parts: str) -> str:
    return os.path.join(config_dir(), *parts)


def vehicle_path(name_or_path: str) -> str:
    """A vehicle file path as given, or a bare name looked up in config/vehicles/."""
    if os.path.exists(name_or_path) or os.sep in name_or_path:
        return name_or_path
    name = name_or_path if name_or_path.endswith('.yaml') else name_or_path + '.yaml'
    return config_path('vehicles', name)


_PARSED: dict[str, tuple[tuple, object]] = {}


def read_yaml(path: str, kind: str, error: type[Exception] = ValueError):
    """The parsed YAML document at `path`; a missing file or bad YAML raises with the path.

    `kind` names the file in the message ('vehicle file', 'mission file', ...); `error` is the
    caller's error type for bad YAML (a ValueError subclass). A file read before and not
    changed since (same size and modification time) is not parsed again: a batch diagnosis
    reads the same vehicle file for every trial, and parsing it takes tens of milliseconds.
    """
    import copy

    import yaml
    try:
        st = os.stat(path)
        stamp = (st.st_mtime_ns, st.st_size)
        hit = _PARSED.get(path)
        if hit is not None and hit[0] == stamp:
            return copy.deepcopy(hit[1])
        with open(path) as f:
            doc = yaml.safe_load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f'{kind} not found: {path}') from None
    except yaml.YAMLError as e:
        raise error(f'{path}: not valid YAML: {e}') from None
    if len(_PARSED) > 32:
        _PARSED.clear()
    _PARSED[path] = (stamp, doc)
    return copy.deepcopy(doc)
