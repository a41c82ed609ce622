"""Bundled graphs (package data)."""
