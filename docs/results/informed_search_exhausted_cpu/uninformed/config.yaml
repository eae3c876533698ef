runs: 10
batch: 10
time_budget: 90.0
bank_seed: 1000
seed: 0
rollout_mode: loop
env_set: []
plan_every_s: 2.0
reactive_period: 4.0
figures: false
policies:
- uninformed
ppo_run: ''
frontier_view_period: 4.0
frontier_plan_every: 4
search_mode: sequential
fusion: true
sweep: false
sweep_p_max:
- 0.5
- 0.7
- 0.95
sweep_n_scale:
- 5.0
- 10.0
- 20.0
- 40.0
- 80.0
sweep_d_half:
- 1.0
- 1.5
- 2.5
- 4.0
sweep_fp_rate:
- 0.0
- 0.1
- 0.3
- 0.6
stop: exhausted
max_time: 150.0
budgets: []
