"""Training: one loop (loop) and the algorithms on it: the PPO teacher (teacher, with ppo and
storage), the DAgger student (student), finetuning (finetune), PPO on partial observations
(direct_ppo) and the MARL evader (marl); run sizes (presets) and curves (curves)."""
