"""Built-in motion models."""
