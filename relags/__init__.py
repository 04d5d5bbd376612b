"""relags: ReLaGS (Relational Language Gaussian Splatting) as a library.

Pure functions over arrays and data frames; orchestration lives in the top-level ``flows``
package. This package never imports Prefect or Dask (``tests/test_layering.py``).
"""

__version__ = "0.1.0"
