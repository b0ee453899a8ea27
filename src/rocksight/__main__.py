"""``python -m rocksight`` is the ``rocksight`` command."""

from rocksight.cli import _entry

_entry()
