"""One module per CLI command (``wdcmm-qp <command>``); each defines ``register(subparsers)``.

:mod:`.common` holds the arguments several commands share. A command module may import anything
in the package (the core and the applications); only :mod:`wdcmm_qp.cli` imports this package.
"""
