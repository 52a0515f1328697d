"""The simulation layer: scenarios (:mod:`.scenario`, the catalogue in
``opspace/scenarios``), the loop (:mod:`.simulate`, its compiled periods :mod:`.fused`),
the result, its metrics, verdict and plots, and the impedance identification of a run.
"""
