"""The shipped formulation files (TOML) and the derivation of the QP; installed as ``wdcmm_qp.formulations``."""
