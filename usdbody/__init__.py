"""usdbody: identity-preserving body-shape modification for UsdSkel assets."""

__version__ = "0.1.0"

# The codeless schema must be known before USD's schema registry is first used.
from .usdio import _plugin as _plugin  # noqa: E402

_plugin.register()
