"""rocksight: perception for field rock-sampling robots."""

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError, RocksightError

__all__ = ["ColoredCloud", "InputError", "RocksightError", "__version__"]
__version__ = "0.1.0"
