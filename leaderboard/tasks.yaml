# Task admission (issue "Leaderboard v2"): which tasks need the image and can be solved from it.
# Every candidate is an env, its train views and its demo count; `mvbench tasks` measures state, pixels and
# blind BC in view over 3 policy seeds on the VALIDATION episodes (never the test episodes a table reports)
# and whether the train camera sees the task's key points, then writes leaderboard/tasks.csv and tasks.md.
# Resumable (the cells are ordinary `mvbench evaluate` cells under `out`):
#
#   mvbench tasks leaderboard/tasks.yaml --dry-run
#   mvbench tasks leaderboard/tasks.yaml --workers 2
#
# Across sessions, from a clean checkout: the finished cells are kept in docs/evidence/tasks-sweep/cells.jsonl.gz;
# restore them first, then resume, then keep them again:
#
#   python -m mvbench.reports.archive unpack docs/evidence/tasks-sweep/cells.jsonl.gz --out runs/tasks
#   mvbench tasks leaderboard/tasks.yaml --workers 2
#   python -m mvbench.reports.archive pack runs/tasks --out docs/evidence/tasks-sweep/cells.jsonl.gz
#
# The demo counts start from what the published ladders needed (docs/evaluation.md: robosuite 300, Fetch 500,
# Meta-World 50); a candidate refused for too few demos gets a second entry with more, chosen here, on
# validation episodes.
out: runs/tasks
split: validation
seeds: [0, 1, 2]
episodes: 20
visibility_episodes: 50
tasks:
  - {env: MultiView-PickPlace-v0, demos: 50}
  - {env: MultiView-Reach-v0, demos: 50}
  - {env: MultiView-Push-v0, demos: 50}
  - {env: MultiView-DrawerOpen-v0, demos: 50}
  - {env: MultiView-ButtonPress-v0, demos: 50}
  - {env: MultiView-DoorOpen-v0, demos: 50}
  - env: MultiView-ButtonPress-v0
    demos: 50
    train_views: right
    note: "the button faces the robot: from front it is behind its box in every episode; right sees it"
  - env: MultiView-DrawerOpen-v0
    demos: 50
    train_views: right
    note: "the handle faces the robot: from front the drawer hides it in most episodes; right sees it"
  - env: MultiView-DoorOpen-v0
    demos: 50
    train_views: right
    note: "the handle faces the robot: from front the door hides it; right sees it"
  # refused at 50 demos for pixels (PickPlace 0.12, Push 0.07, Reach 0.12 in view; state 1.00, 1.00, 0.85):
  # the second entries give the pixels baseline more demos, as the robosuite and Fetch ladders needed
  - {env: MultiView-PickPlace-v0, demos: 300}
  - {env: MultiView-Push-v0, demos: 300}
  - {env: MultiView-Reach-v0, demos: 200}
  # PickPlace's pixels went 0.12 (50 demos) -> 0.52 (300): one more step
  - {env: MultiView-PickPlace-v0, demos: 600}
  # refused for blind (ButtonPress from right 0.22, DrawerOpen 0.65: Meta-World draws them from a 20 cm strip, so
  # an open-loop replay hits them): the wide variants draw them from a 50 cm box, trained from right
  - {env: MultiView-ButtonPressWide-v0, demos: 100}
  - {env: MultiView-DrawerOpenWide-v0, demos: 100}
  # Push-v0's goal is hidden by the table's front wall in 14% of the episodes from front; v1's views look down
  # from 40 deg instead of 30
  - {env: MultiView-Push-v1, demos: 300}
  # Lift is refused for blind (0.40: robosuite places the cube within 3 cm); the wide variant within 12 cm
  - {env: MultiView-LiftWide-v0, demos: 600}
  - {env: MultiView-Lift-v0, demos: 300}
  - {env: MultiView-Stack-v0, demos: 300}
  - {env: MultiView-FetchReach-v0, demos: 500}
  - {env: MultiView-FetchPush-v0, demos: 500}
  - {env: MultiView-FetchPickAndPlace-v0, demos: 500}
  # FetchPush's pixels reached 0.57 at 500 demos (state 0.97, blind 0.07): more demos, as PickPlace needed
  - {env: MultiView-FetchPush-v0, demos: 1000}
  - {env: MultiView-FetchPush-v0, demos: 2000}
  # robosuite's pick-and-place (one can, from one bin into its quarter of the other), added for ViPILA's Table 3
  # (leaderboard/claims.yaml); not measured yet
  - {env: MultiView-PickPlaceCan-v0, demos: 300}
