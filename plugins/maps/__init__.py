"""Built-in map sources."""
