# One dynamics model's prediction for an executed skill, scored against the observed outcome.
string model              # simulator | analytical-pick-place | analytical-drawer
float64[] predicted       # predicted next state (layout in the file's `episode` metadata)
float64 deviation         # metres, against the observed next state
float64 compute_time_s    # wall time the model took for this prediction
