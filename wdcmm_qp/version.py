"""The package version (one place; ``wdcmm_qp.__version__`` re-exports it)."""

__version__ = "0.1.0"
