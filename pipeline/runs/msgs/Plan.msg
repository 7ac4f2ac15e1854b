# The plan the planner found (or not) and its statistics.
std_msgs/Header header
string method             # ours | one-queue | simulator-only | analytical-only | random-model
bool plan_found
PlanStep[] steps
string stats_json         # planner statistics as a JSON object
