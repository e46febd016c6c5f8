"""Acquisition in the latent space: the search box, Eq. (8)'s variable kappa, UCB (Eqs. 4, 5)
and the batch of Algorithm 1 with pending points."""
