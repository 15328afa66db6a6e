"""ham_rc_msgs_py."""
