#!/usr/bin/env bash
# Build the packing_msgs rosidl package with plain CMake and install it into a venv.
#
# Usage: scripts/build_interfaces.sh VENV
#
# The ROS 2 Jazzy wheels in VENV provide ament_cmake and the rosidl generators.
# Their exported CMake files name the Python and numpy include paths of the machine
# the wheels were built on; this script first points those at VENV's own (an
# idempotent rewrite), then configures, builds and installs out of tree under
# build/packing_msgs. A second run with nothing changed only checks and reinstalls
# up-to-date files.
set -euo pipefail

die() {
    echo "build_interfaces.sh: error: $*" >&2
    exit 1
}

[[ $# -eq 1 ]] || die "usage: $0 VENV (the virtual environment holding the ROS 2 wheels, e.g. .venv)"

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[[ -d "$1" ]] || die "venv '$1' does not exist; create it first (make venv, or python3.11 -m venv $1 && $1/bin/pip install -r requirements.txt)"
VENV="$(cd "$1" && pwd)"
PYTHON="$VENV/bin/python"
export PATH="$VENV/bin:$PATH"  # a cmake installed with pip into the venv counts too
SOURCE_DIR="$REPO_ROOT/src/packing_msgs"
BUILD_DIR="$REPO_ROOT/build/packing_msgs"

command -v cmake >/dev/null 2>&1 \
    || die "cmake not found on PATH; install it (Debian/Ubuntu: apt-get install cmake, or: $VENV/bin/pip install cmake) and rerun"
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 \
    || die "no C compiler found (cc/gcc); install one (Debian/Ubuntu: apt-get install build-essential) and rerun"
command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 \
    || die "no C++ compiler found (c++/g++); install one (Debian/Ubuntu: apt-get install build-essential) and rerun"
[[ -x "$PYTHON" ]] || die "$PYTHON not found; '$VENV' is not a Python virtual environment"
[[ -f "$VENV/share/ament_cmake/cmake/ament_cmakeConfig.cmake" ]] \
    || die "ament_cmake is not installed in $VENV; run $VENV/bin/pip install -r $REPO_ROOT/requirements.txt"
[[ -f "$VENV/share/rosidl_default_generators/cmake/rosidl_default_generatorsConfig.cmake" ]] \
    || die "rosidl_default_generators is not installed in $VENV; run $VENV/bin/pip install -r $REPO_ROOT/requirements.txt"

# Point the wheels' exported Python/numpy include directories at this venv's.
"$PYTHON" - "$VENV" <<'PY'
import pathlib
import re
import sys
import sysconfig

import numpy

venv = pathlib.Path(sys.argv[1])
python_include = sysconfig.get_paths()["include"]
numpy_include = numpy.get_include()
if not pathlib.Path(python_include, "Python.h").is_file():
    sys.exit(f"build_interfaces.sh: error: Python.h not found in {python_include}; "
             "install the Python development headers (Debian/Ubuntu: apt-get install python3-dev)")
include_line = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES ")([^"]*)(")')


def fixed_path(path: str) -> str:
    if re.search(r"numpy/(_core|core)/include/?$", path):
        return numpy_include
    if re.search(r"include/python3\.\d+/?$", path):
        return python_include
    return path


def fixed_line(match: re.Match) -> str:
    paths = ";".join(fixed_path(p) for p in match.group(2).split(";"))
    return match.group(1) + paths + match.group(3)


rewritten = 0
for export in sorted(venv.glob("share/*/cmake/export_*__rosidl_generator_pyExport.cmake")):
    text = export.read_text()
    new_text = include_line.sub(fixed_line, text)
    if new_text != text:
        export.write_text(new_text)
        rewritten += 1
if rewritten:
    print(f"build_interfaces.sh: pointed {rewritten} rosidl_generator_py export files at "
          f"{python_include} and {numpy_include}")
PY

# A build tree configured for another prefix or interpreter would install to the wrong place.
CACHE="$BUILD_DIR/CMakeCache.txt"
cache_value() {
    sed -n "s/^$1:[A-Z]*=//p" "$CACHE"
}
if [[ -f "$CACHE" ]] && [[ "$(cache_value CMAKE_INSTALL_PREFIX)" != "$VENV" \
        || "$(cache_value Python3_EXECUTABLE)" != "$PYTHON" ]]; then
    echo "build_interfaces.sh: $BUILD_DIR was configured for another venv; starting it afresh"
    rm -rf "$BUILD_DIR"
fi

export AMENT_PREFIX_PATH="$VENV"
# No CMAKE_BUILD_TYPE: unoptimised, the generated code builds in about 55 s instead of
# 85 s (2 cores) and (de)serialises messages just as fast. Once configured, cmake
# --build reconfigures by itself when CMakeLists.txt or an interface file changes.
CONFIGURED_STAMP="$BUILD_DIR/.configured"
if [[ ! -f "$CONFIGURED_STAMP" ]]; then
    cmake -S "$SOURCE_DIR" -B "$BUILD_DIR" \
        -DCMAKE_PREFIX_PATH="$VENV" \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DPython3_EXECUTABLE="$PYTHON" \
        -DBUILD_TESTING=OFF
    touch "$CONFIGURED_STAMP"
fi
cmake --build "$BUILD_DIR" --parallel "${BUILD_JOBS:-2}"
if ! install_log="$(cmake --install "$BUILD_DIR" 2>&1)"; then
    echo "$install_log" >&2
    die "cmake --install $BUILD_DIR failed; see the output above"
fi
echo "build_interfaces.sh: $(grep -c '^-- Installing:' <<<"$install_log" || true) files installed," \
    "$(grep -c '^-- Up-to-date:' <<<"$install_log" || true) already up to date"

"$PYTHON" -c "from packing_msgs.msg import Placement; from packing_msgs.srv import PlanPacking" \
    || die "packing_msgs was installed into $VENV but does not import; see the output above"
echo "build_interfaces.sh: packing_msgs installed into $VENV"
