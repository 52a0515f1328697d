"""The studies: measurements made of many runs. The thesis's claims (:mod:`.claims`),
Monte-Carlo sweeps and tuning, the bandwidth, observer, contact, smooth-change and Franka
studies, the impedance and the dynamics identification, and the 3-D replay.
"""
