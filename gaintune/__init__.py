"""gaintune: controller-gain tuning for robot manipulators."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gaintune")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
