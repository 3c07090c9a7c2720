# Figure 5: the training episodes of Table 1's learning runs, with the experts' evaluation level per route.
description: "Figure 5: training-episode TR against env steps, per route"
notebook: table1_driving_performance
runs:
  - from: table1
