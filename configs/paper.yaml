# The paper's published numbers (its LaTeX source, Tables 1-4; CARLA 0.9.10). RC in percent; a TR the paper
# prints as "-" is null. Not comparable in absolute terms with this project's town.

table1:               # method -> route -> [TR, RC]
  sirl: {route00: [12.30, 100], route01: [15.52, 100], route02: [12.00, 100], route03: [13.21, 100]}
  sparse-expert: {route00: [8.73, 100], route01: [14.41, 100], route02: [10.39, 100], route03: [12.27, 100]}
  sac: {route00: [null, 5.42], route01: [null, 8.15], route02: [null, 8.60], route03: [null, 4.80]}
  residual: {route00: [null, 5.55], route01: [null, 7.94], route02: [null, 10.01], route03: [null, 12.3]}
  kl: {route00: [null, 4.46], route01: [null, 5.81], route02: [null, 6.25], route03: [null, 6.48]}
  dense-expert: {route00: [14.2, 100], route01: [17.43, 100], route02: [16.23, 100], route03: [15.87, 100]}

table2:               # SIRL on Route00: sigma_psi -> [RC, TR]
  0.1: [100, 13.63]
  0.05: [100, 14.89]
  0.01: [100, 15.19]
  0.005: [100, 14.87]
  0.001: [100, 14.37]

table3:               # first training episode: method -> [RC %, outside route lanes %, collisions, red lights]
  sirl: [100, 0, 4, 0]
  kl: [2.42, 22.26, 1, 0]
  residual: [4.94, 2.26, 1, 0]
  sac: [2.68, 32.2, 2, 1]

table4:               # the unseen Test Route: method -> [TR, RC]
  sirl: [12.90, 100]
  sparse-expert: [12.27, 100]
  sac: [null, 6.78]
  residual: [null, 7.62]
  kl: [null, 4.96]
  dense-expert: [17.58, 100]

tr_gain_over_sparse_pct: 15.79   # SIRL's TR over the sparse expert's, summed over the four routes of Table 1
