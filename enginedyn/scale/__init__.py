"""Batch work on many processes or machines: execution backends on Dask, engine maps (docs/scale.md).

:mod:`.executor` runs chunks of work in-process, on a local Dask cluster or on an existing Dask
scheduler; :mod:`.grid` parses grids and point lists; :mod:`.engine_map` computes steady states
over them, one warm-started row per chunk.
"""
