"""mpc_follower: linearized model predictive path following for differential-drive robots."""

__version__ = '0.1.0'
