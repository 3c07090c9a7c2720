# The paper's sigma_psi values (sigma_psi 0.01, the default, is Table 1's run); its "sigma_psi^2 is defined as a
# hyper-parameter" may mean variances, so the second group reads them so (sigma_psi = sqrt(value)).
description: "Table 2: SIRL's RC and TR on route00 for each sigma_psi"
notebook: table2_sigma_study
parameters:
  sigmas: [0.1, 0.05, 0.01, 0.005, 0.001]
runs:
  - methods: [sirl]
    routes: first
    budget: steps
    eval_routes: train+generalise
    sigma_psi: {param: sigmas}
  - methods: [sirl]
    routes: first
    budget: steps
    eval_routes: train+generalise
    sigma_psi: {param: sigmas, read_as: variance}
profiles:
  smoke: {parameters: {sigmas: [0.1, 0.01]}}
  paper: {seeds: [0, 1, 2]}  # 10 values at 3 seeds (0.01 is Table 1's SIRL): 27 runs of 30k steps, not 45
