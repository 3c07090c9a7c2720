# The methods: one entry each, read by sirl.registry (the only list of method names in the package).
#
#   class:   the agent's class, or the expert's (module:name).
#   label:   the name tables and figures print.
#   acts:    how the trained model acts in the env
#            composite - SIRL's composite policy phi (fused with the prior) or, in rl-only mode, its ensemble
#            policy    - the model's own action (the prior is not used when acting)
#            prior+residual - the prior's action plus the model's residual (rl-only: the residual alone)
#            expert    - a hand-crafted expert (no model)
#   sigma_psi: whether the method takes the prior's std sigma_psi (its default is the class's own:
#            sirl.agents.sirl.SIGMA_PSI_DEFAULT, sirl.agents.kl.KL_SIGMA_PSI_DEFAULT)
#   role:    ours (the method the paper proposes), prior (the control prior it learns from), reference (the
#            privileged expert): the tables' comparisons read it
#   colour:  its colour in figures (matplotlib)
#   hyper:   stable-baselines3 keyword arguments on top of `learner_hyper` (net_arch: hidden layer widths of
#            every actor and critic network)
#
# Changing a value here changes the run specs that use it, so the runner computes those runs afresh.

learner_hyper:        # every learning method: the paper's Adam lr 1e-3 and gamma 0.99, BCF's batch of 100 and nets
  learning_rate: 1.0e-3
  gamma: 0.99
  batch_size: 100
  learning_starts: 100
  net_arch: [256, 256]
  device: cpu

methods:              # in the paper's row order (Table 1)
  sirl:
    class: sirl.agents.sirl:SIRL
    label: SIRL (ours)
    role: ours
    colour: C0
    acts: composite
    sigma_psi: true
    hyper:
      n_agents: 3     # the paper's ensemble of 3 SAC learners
  sparse-expert:
    class: sirl.experts:SparseExpert   # the dense expert queried every 5 m: the control prior
    label: Sparse expert
    role: prior
    acts: expert
  sac:
    class: stable_baselines3:SAC
    label: SAC
    colour: C3
    acts: policy
  residual:
    class: sirl.agents.residual:ResidualSAC
    label: Residual RL
    colour: C2
    acts: prior+residual
  kl:
    class: sirl.agents.kl:KLSAC
    label: KL-regularised SAC
    colour: C4
    acts: policy
    sigma_psi: true
  dense-expert:
    class: sirl.experts:DenseExpert    # a privileged autopilot (the paper's CARLA autopilot)
    label: Expert (dense)
    role: reference
    acts: expert
