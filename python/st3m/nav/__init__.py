"""The navigation filter: IMU + delayed position/velocity (``st3m_nav`` in the C core).

:mod:`st3m.nav.reference` is a float64 numpy reference of the same algorithm,
readable and used by the parity tests; :mod:`st3m.nav.cbind` binds the C
implementation from the host library, which is the one that flies.
"""
