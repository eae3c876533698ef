"""jaxrobot: a JAX-vectorised simulator of mobile robots that search for objects."""
from . import worlds, sensors

__version__ = "0.1.0"
__all__ = ["worlds", "sensors"]
