"""rocksight: perception for field rock-sampling robots."""

from rocksight.errors import InputError, RocksightError

__all__ = ["ColoredCloud", "InputError", "RocksightError", "__version__"]
__version__ = "0.1.0"


def __getattr__(name: str):
    # ColoredCloud needs numpy: imported on first use, so that `rocksight --help` and the
    # commands that do not touch a cloud start without it
    if name == "ColoredCloud":
        from rocksight.cloud import ColoredCloud

        return ColoredCloud
    raise AttributeError(f"module 'rocksight' has no attribute {name!r}")
