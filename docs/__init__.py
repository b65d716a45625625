"""The documentation pages (Markdown); installed as ``wdcmm_qp.docs``.

Data, no code (imports nothing); ``wdcmm-qp docs`` says where they are (:mod:`wdcmm_qp.commands.docs`),
and ``make docs`` builds them into a site with MkDocs (``mkdocs.yml`` at the top of the checkout).
"""
