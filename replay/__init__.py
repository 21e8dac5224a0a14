"""Replay: Algorithm 2 open loop over logs, closed loop in the MuJoCo twin, comparisons."""
