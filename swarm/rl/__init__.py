"""The paper's RL baseline at run time, in numpy: what a robot observes (`observe`) and the
shared policy that maps it to a task (`policy`). Training (torch, PPO) is swarm.learn.ppo;
the environment it trains on is swarm.env."""
