"""rocksight demo command (being written)."""
