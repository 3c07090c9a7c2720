description: "Figure 5: training-episode TR against env steps, per route"
notebook: table1_driving_performance
runs:
  - from: table1
