# The shipped prior (agents/data/prior_bezier.*): SAC policy pretrained by behaviour cloning on
# NLP optima of the default task distribution (Earth to sampled targets, see envs/tasks.py).
# Reproduce with:  shaping-rl train configs/rl/bezier-sac.yaml --out out/rl/bezier-sac
algo: sac
env_id: shaping/BezierRendezvous-v0
env_kwargs: {}
seed: 0
n_envs: 1
n_timesteps: 0            # RL fine-tuning steps after pretraining; 0 keeps the cloned policy
policy: MlpPolicy
policy_kwargs: {net_arch: [128, 128]}
learning_rate: 3.0e-4
normalize: false
eval_freq: 500
n_eval_episodes: 20
checkpoint_freq: 1000
pretrain: {samples: 600, epochs: 400, batch_size: 64, learning_rate: 1.0e-3}
hyperparams: {learning_starts: 100, buffer_size: 20000}
