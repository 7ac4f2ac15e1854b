# One executed skill: what was observed before and after, and what every model predicted.
std_msgs/Header header    # stamped at t_end, frame `world`
int32 index               # position in the episode, from 0
string skill              # pick | lift-and-drop | open-drawer
float64[] params          # skill parameters (order per skill, see planner.constants.SKILL_PARAMS)
float64[] state_before    # observed state
float64[] state_after     # observed state
float64[] true_before     # ground-truth state, for analysis only; empty if unknown
float64[] true_after      # ground-truth state, for analysis only; empty if unknown
bool terminated           # the skill's termination condition was met
float64 exec_time_s       # simulated execution time of the skill
float64 t_start           # simulated seconds since the episode's start
float64 t_end
ModelPrediction[] predictions
