"""The bottom layer: what every other layer builds on. The robot model on Pinocchio
(:mod:`.model`), rotations, the friction law and the torque filters both the plant and the
controllers use, the measurement a controller sees, the scenario schema, errors, and the
bridge to the compiled extension (:mod:`.native`).
"""
