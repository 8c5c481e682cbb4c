"""Registers this package's parts with Foci (entry point `foci_segmentation` in the group `foci`).

Only light modules (configs) are imported here; implementations load when a part is built.
"""

from foci_core import hookimpl  # noqa: F401
