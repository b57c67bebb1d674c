"""Command-line tools of mpc_follower: demo, analyze, recover, benchmark."""
