"""System identification from flight logs.

Readers in :mod:`~quadctl.identify.logs`, the fit in :mod:`~quadctl.identify.fit`, the vehicle it
gives in :mod:`~quadctl.identify.vehicle`.
"""
