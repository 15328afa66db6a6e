"""ham_rc_learner."""
