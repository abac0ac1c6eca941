"""Training the learned methods: NAC's data, training and evaluation (`swarm nac`). Torch
only in `train`; the networks themselves live in `swarm.nac` (what agents run)."""
