"""Orchestration: Prefect flows and tasks on Dask, the artifact store, and the ``relags`` CLI.

No science lives here: a task loads from paths, calls one ``relags`` function, writes Parquet
atomically and returns a small record.
"""
