"""Built-in sign parser plugins."""
