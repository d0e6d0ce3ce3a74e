"""Automatic tuning of the controller against an uncertainty set (``mamr-host tune``).

:mod:`.space` says what may change, :mod:`.tuner` searches it with CMA-ES, :mod:`.report`
gathers the evidence for the tuned design.
"""
