"""The paper's own: its localization method (Eqs. 5–13, :mod:`~ftlog.paper.method`), its
printed tables (:mod:`~ftlog.paper.tables`), its simulated experiments
(:mod:`~ftlog.paper.experiments`) and ``ftlog reproduce paper``
(:mod:`~ftlog.paper.reproduce`)."""
