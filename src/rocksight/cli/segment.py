"""rocksight segment command (being written)."""
