"""Foci core: interfaces, data types, plugin registry, recipes and the pipeline that joins them.

It imports no plugin; parts are found through the entry-point group `foci`.
"""

from importlib import metadata as _metadata

from foci_core.plugins.hookspecs import hookimpl

try:
    __version__ = _metadata.version("foci")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["hookimpl", "__version__"]
