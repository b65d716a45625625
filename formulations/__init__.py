"""The shipped formulation files (TOML) and the derivation of the QP; installed as ``wdcmm_qp.formulations``.

Data, no code (imports nothing); loaded by :func:`wdcmm_qp.formulation.load_formulation`.
"""
