# PPO from scratch on the Fourier environment (pure RL baseline).
algo: ppo
env_id: shaping/FourierRendezvous-v0
seed: 2
n_timesteps: 4096
policy: MlpPolicy
policy_kwargs: {net_arch: [64, 64]}
learning_rate: 3.0e-4
hyperparams: {n_steps: 256, batch_size: 64}
