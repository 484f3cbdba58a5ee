mode: residual       # nominal + learned residual (clipped to the per-step limits); the policy can advance or veto release
