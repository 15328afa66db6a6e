"""ham_rc_plant."""
