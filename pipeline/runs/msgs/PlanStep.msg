# One step of a plan as the search saw it.
string skill
float64[] params
string model              # model that predicted this step during search
float64[] predicted       # the search's predicted state after the step
