"""rocksight evaluate command (being written)."""
