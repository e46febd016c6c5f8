"""The propose stage: batch UCB picks -> decoded trajectories -> proposal MCAPs + manifest."""
