"""Learned residual models: RINA basis network Psi, discriminator zeta, MLP baseline."""
