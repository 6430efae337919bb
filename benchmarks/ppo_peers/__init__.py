"""Our PPO side by side with rsl_rl's PPO (rsl-rl-lib) on the same world, hyperparameters and
network sizes: the quick lookahead teacher vs the random evader.

    python -m benchmarks.ppo_peers [--iterations 100] [--seeds 0 1 2] [--num-envs 1024]
        [--eval-every 2] [--ics 200] [--target 0.9] [--ablations] [--threads 1]

For each seed: our PPO (learning.training.teacher.train, preset quick) and rsl_rl's
OnPolicyRunner on learning.adapters.rsl_rl.RslRlVecEnv with learning.adapters.rsl_rl.runner_config
(the same settings), the same iteration count and the same first world (seed). Every eval_every
iterations both are played greedily on the same fixed ICs (loop.greedy_eval: seed-0 ICs, the
random evader's seed-0 streams). Rows: env steps, training wall-clock (evaluation time
excluded) and the greedy capture rate.

--ablations adds variants, each trained for --ablation-iterations: our PPO with one of the two
things it took from rsl_rl undone (ours+global-clip: one grad-norm clip over actor and critic
together; ours+no-bootstrap: time-outs terminal) or both (ours+before: our PPO before this
benchmark), and rsl_rl moved one step towards that former PPO: the global clip, time-outs
terminal, our lookahead encoder network and small last-layer init, and all three together.

Writes results/benchmarks/ppo_peers.{md,json,png}; run directories go to --runs.

The modules: `runs` trains the learners (and the gradient-norm diagnostic) and needs
rsl-rl-lib; `stats` summarises their rows; `report` writes the .json, .png and .md (--report-only
rewrites them from the .json without rsl-rl-lib); `__main__` is the command.
"""
