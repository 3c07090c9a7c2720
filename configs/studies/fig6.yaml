description: "Figure 6: first-episode actions against the control prior's"
notebook: table3_first_episode
runs:
  - from: table3
