"""Built-in plugins. Each module is an entry point of the ``signloc`` group (pyproject.toml)."""
