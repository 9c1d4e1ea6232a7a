"""swarmbus: automatic navigation of magnetic microrobot swarms over Eclipse Zenoh, recorded to MCAP."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swarmbus")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

from swarmbus.contract.hookspecs import hookimpl  # noqa: E402
from swarmbus.contract.plugin import Plugin, param  # noqa: E402

__all__ = ["Plugin", "__version__", "hookimpl", "param"]
