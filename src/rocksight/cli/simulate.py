"""rocksight simulate command (being written)."""
