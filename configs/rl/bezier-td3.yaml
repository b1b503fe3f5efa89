# TD3 with a short RL fine-tuning after pretraining.
algo: td3
env_id: shaping/BezierRendezvous-v0
seed: 1
n_timesteps: 2000
policy: MlpPolicy
policy_kwargs: {net_arch: [128, 128]}
learning_rate: 1.0e-4
pretrain: {samples: 400, epochs: 200}
hyperparams: {learning_starts: 200, buffer_size: 20000}
