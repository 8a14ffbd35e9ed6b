"""pss_opt."""
