"""rocksight pose command (being written)."""
