# Figure 6: the executed actions of Table 3's runs in their first training episode, against the prior's.
description: "Figure 6: first-episode actions against the control prior's"
notebook: table3_first_episode
runs:
  - from: table3
