"""
Packages and their executables, looked up in the ament resource index (``AMENT_PREFIX_PATH``).

The rules are ros2pkg's: a package is a marker file in
``<prefix>/share/ament_index/resource_index/packages/``, the first prefix on the path wins, and
its executables are the executable files under ``<prefix>/lib/<package>/``.
"""

import os
from typing import Dict, List, Optional

PACKAGE_NOT_FOUND = 'Package not found'


def get_package_prefixes() -> Dict[str, str]:
    """Return every package of the ament index mapped to its install prefix."""
    from ament_index_python.packages import get_packages_with_prefixes

    try:
        return get_packages_with_prefixes()
    except OSError as error:
        raise RuntimeError(
            f'{error}: source a workspace first (e.g. `source install/setup.bash`)') from None


def get_package_names() -> List[str]:
    """Return the names of all packages of the ament index, sorted."""
    return sorted(get_package_prefixes())


def get_prefix_path(package_name: str) -> Optional[str]:
    """Return the install prefix of a package, or None when the index has no such package."""
    return get_package_prefixes().get(package_name)


def get_executable_paths(package_name: str) -> List[str]:
    """
    Return the paths of a package's executables, sorted, as ``ros2 pkg executables`` lists them.

    :raises RuntimeError: ``Package not found`` when the index has no such package.
    """
    prefix = get_prefix_path(package_name)
    if prefix is None:
        raise RuntimeError(PACKAGE_NOT_FOUND)
    paths = []
    library = os.path.join(prefix, 'lib', package_name)
    for directory, subdirectories, file_names in os.walk(library):
        subdirectories[:] = sorted(name for name in subdirectories if not name.startswith('.'))
        for file_name in sorted(file_names):
            path = os.path.join(directory, file_name)
            if os.access(path, os.X_OK):
                paths.append(path)
    return paths


def get_executable_path(package_name: str, executable_name: str) -> Optional[str]:
    """
    Return the path of one executable of a package, or None when it has none of that name.

    :raises RuntimeError: when the package is unknown or several executables share the name.
    """
    matches = [path for path in get_executable_paths(package_name)
               if os.path.basename(path) == executable_name]
    if len(matches) > 1:
        raise RuntimeError('Multiple executables found:\n' + '\n'.join(matches))
    return matches[0] if matches else None
