#!/usr/bin/env bash
# Build the interface packages of interfaces/ into a virtualenv holding ROS 2 Jazzy's PyPI
# wheels, where the wheels lack them (today: tf2_msgs, for /tf_static):
#     interfaces/build.sh .venv
# A package already importable (a sourced ROS install, an earlier build) is left alone.
# Needs cmake and a C/C++ compiler. The result installs like the wheels do: libraries in
# VENV/lib, share/<pkg>, the Python module in site-packages.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$(cd "${1:?usage: build.sh VENV}" && pwd)"
py="$venv/bin/python"
tools="$venv/interface-tools"
site="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
pyver="$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
for pkg in tf2_msgs; do
    if "$py" -c "import $pkg.msg" 2>/dev/null; then
        continue
    fi
    if [ ! -d "$tools/share/ament_cmake" ]; then
        "$py" -m pip install --quiet --no-deps --prefix "$tools" -r "$here/requirements.txt"
    fi
    build="$venv/interface-build/$pkg"
    rm -rf "$build" && mkdir -p "$build"
    (
        cd "$build"
        export AMENT_PREFIX_PATH="$tools:$venv" PATH="$venv/bin:$PATH"
        export PYTHONPATH="$tools/lib/python$pyver/site-packages"
        cmake "$here/$pkg" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$tools;$venv" \
            -DCMAKE_INSTALL_PREFIX="$venv" -DPYTHON_INSTALL_DIR="${site#"$venv"/}" \
            -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF >cmake.log 2>&1 \
            || { tail -40 cmake.log >&2; exit 1; }
        make -j2 install >make.log 2>&1 || { tail -40 make.log >&2; exit 1; }
    )
    "$py" -c "import $pkg.msg" || { echo "build.sh: $pkg built but does not import" >&2; exit 1; }
    echo "interfaces: built $pkg into $venv"
done
