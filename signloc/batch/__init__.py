"""Batch work on Dask (docs/batch.md)."""
