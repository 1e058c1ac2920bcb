"""Make the ``ros-jazzy-*`` wheels of an environment usable as a build prefix for colcon.

The wheels install a ROS prefix into the environment itself (``share/``, ``lib/``, ``include/``),
but the CMake export files of their generated Python type supports
(``share/<pkg>/cmake/export_<pkg>__rosidl_generator_pyExport.cmake``) still name the
interpreter of the machine that built the wheels::

    /opt/python/cp311-cp311/include/python3.11
    /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include

CMake refuses an imported target whose include directory does not exist, so no interface
package that depends on them (``dafoes_msgs`` depends on std_msgs and geometry_msgs) can be
configured. This rewrites those two paths to the include directories of this environment's
Python and numpy. It is idempotent and touches only files under the environment's prefix.

Usage: ``python tests/ros_env/fixup_wheels.py`` with the environment's interpreter.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

#: Include paths of the wheel build machine (manylinux ``/opt/python/cpXY-cpXY``).
BUILD_NUMPY_INCLUDE = re.compile(
    r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include'
)
BUILD_PYTHON_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+')


def fix_prefix(prefix: Path) -> list[Path]:
    """Rewrite the build-machine include paths in the CMake files under ``prefix``; return those changed."""
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    changed = []
    for path in sorted(prefix.glob('share/*/cmake/*.cmake')):
        text = path.read_text()
        fixed = BUILD_PYTHON_INCLUDE.sub(python_include, BUILD_NUMPY_INCLUDE.sub(numpy_include, text))
        if fixed != text:
            path.write_text(fixed)
            changed.append(path)
    return changed


def main() -> int:
    """Fix the environment of the running interpreter; print what changed."""
    prefix = Path(sys.prefix)
    if not (prefix / 'share' / 'ament_index').is_dir():
        print(f'fixup_wheels: {prefix} holds no ROS wheels (no share/ament_index)', file=sys.stderr)
        return 1
    changed = fix_prefix(prefix)
    print(f'fixup_wheels: {len(changed)} CMake export file(s) of {prefix} point at this Python and numpy')
    return 0


if __name__ == '__main__':
    sys.exit(main())
