"""Ray, an optional extra (``pip install 'sb3_fdmarl[ray]'``): imported only where a feature needs it."""

from typing import Any


def import_ray(feature: str = "engine='ray'") -> Any:
    """The ``ray`` module, or an ``ImportError`` saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise ImportError(f"{feature} needs Ray: pip install 'sb3_fdmarl[ray]'") from error
    return ray
